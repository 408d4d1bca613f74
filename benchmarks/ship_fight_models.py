"""Copy benchmark-trained models into the package as the defaults of ``gfnn fight``.

    python benchmarks/ship_fight_models.py --gesture runs/gesture_bench_onset_cut/seed0/model.json \
        --sword runs/sword_bench/gfnn/seed0/model.json

The gesture model is re-saved as is (float32, ~0.2 MB); the sword model with float16 expert
weights (half the size; the numpy runtime computes in float32). Each copy records where it came
from (``info.shipped_from``: source file, its sha256, the command that trained it if the run
recorded one); ``src/gfnn/interaction/models/README.md`` says in words what is shipped (by hand).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import ROOT  # noqa: E402

from gfnn.io.modelfile import model_paths, sha256_file  # noqa: E402

DEST = ROOT / "src" / "gfnn" / "interaction" / "models"


def _source(path: Path) -> dict:
    j, s = model_paths(path)
    run = j.parent / "run.json"
    info = {"file": str(j.relative_to(ROOT)) if j.is_relative_to(ROOT) else str(j), "sha256": sha256_file(s)}
    if run.exists():
        r = json.loads(run.read_text())
        info.update({k: r.get(k) for k in ("steps", "parameters", "val_loss") if k in r})
        info["command"] = (r.get("meta") or {}).get("command")
    return info


def ship_gesture(src: Path) -> Path:
    from gfnn.gesture.runtime import load_gesture_model, save_gesture_model

    m = load_gesture_model(src)
    tensors = {"input.mean": m.mean, "input.std": m.std}
    for i, (w, b) in enumerate(zip(m.weights, m.biases)):
        tensors[f"layer{i}.weight"], tensors[f"layer{i}.bias"] = w, b
    meta = {**m.meta, "shipped_from": _source(src)}
    return save_gesture_model(DEST / "gesture", m.config, tensors, meta)


def ship_sword(src: Path) -> Path:
    from gfnn.io import load_model, save_model

    pred = load_model(src)
    pred.meta = {**pred.meta, "shipped_from": _source(src)}
    return save_model(DEST / "sword", pred, weights_dtype="float16")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--gesture", type=Path)
    ap.add_argument("--sword", type=Path)
    a = ap.parse_args(argv)
    DEST.mkdir(parents=True, exist_ok=True)
    if a.gesture:
        print(f"wrote {ship_gesture(a.gesture)}")
    if a.sword:
        print(f"wrote {ship_sword(a.sword)}")
    print(f"now say in {(DEST / 'README.md').relative_to(ROOT)} what was shipped and the command that trained it")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
