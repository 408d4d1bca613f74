"""benchmarks/gesture_arch.py: the paired comparison of the gesture architectures (amendment of
2026-12-21 06:04 in docs/results/gesture_protocol.md)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gfnn.gesture.evaluate import evaluate
from gfnn.gesture.model import GestureNetConfig
from gfnn.gesture.procedural import generate_dataset
from gfnn.gesture.runtime import load_gesture_model
from gfnn.gesture.train import GestureTrainConfig, train_gesture


@pytest.fixture(scope="module")
def ga(bench_script):
    return bench_script("gesture_arch")


def test_verdict_and_welch(ga):
    assert ga.verdict([0.01, 0.05], +1) == "thesis holds" and ga.verdict([-0.05, -0.01], +1) == "reversed"
    assert ga.verdict([-0.01, 0.05], +1) == "no difference shown"
    assert ga.verdict([-0.05, -0.01], -1) == "thesis holds" and ga.verdict([0.01, 0.05], -1) == "reversed"
    assert ga.welch([1.0], [0.0, 1.0]) is None
    lo, hi = ga.welch([1.0, 1.1, 0.9], [0.0, 0.1, -0.1])
    assert lo < 1.0 < hi and lo > 0.5


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A dilated and a frame run, each 2 tiny seeds, evaluated on 2 short test takes."""
    root = tmp_path_factory.mktemp("arch_runs")
    train, test, idle = generate_dataset(3, 2, 8.0), generate_dataset(4, 3, 8.0), generate_dataset(5, 1, 6.0, idle_only=True)
    dirs = {}
    for arch in ("dilated", "frame"):
        dirs[arch] = root / arch
        for seed in (0, 1):
            out = dirs[arch] / f"seed{seed}"
            _, _, path = train_gesture(train, generate_dataset(6, 1, 6.0), GestureNetConfig(hidden=(6, 6), arch=arch),
                                       GestureTrainConfig(epochs=2, seed=seed, sequence_frames=400, progress=False,
                                                          val_every_epochs=1), out_dir=out)
            ev = evaluate(load_gesture_model(path), test, idle, bootstrap=10)
            ev.update(epochs=2, seed=seed, arch=arch)
            (out / "eval.json").write_text(json.dumps(ev, default=float))
    dirs["window"] = root / "window"            # no run yet: reported as missing
    return dirs, test


def test_paired_bootstrap_of_identical_models_is_exactly_zero(ga, runs):
    dirs, test = runs
    m = load_gesture_model(dirs["frame"] / "seed0" / "model.json")
    st = ga.take_stats_of(m, test)
    boot = ga.paired_bootstrap({"dilated": [st], "frame": [st]}, resamples=50)
    for k in ga.METRICS:
        assert np.array_equal(boot["dilated"][k], boot["frame"][k], equal_nan=True)   # the same players
    assert np.nanstd(boot["frame"]["progress_mae_mid"]) > 0                           # ... resampled


def test_compare_and_page(ga, runs):
    dirs, test = runs
    res = ga.compare(resamples=40, rounds=2, frames=60, runs_dirs=dirs, test=test, epochs=2)
    assert set(res["architectures"]) == {"dilated", "frame"} and set(res["comparisons"]) == {"frame"}
    row = res["comparisons"]["frame"]["strike_recall"]
    d = res["architectures"]["dilated"]["metrics"]["strike_recall"]["value"]
    f = res["architectures"]["frame"]["metrics"]["strike_recall"]["value"]
    assert row["difference"] == pytest.approx(d - f)
    assert row["bootstrap_ci95"][0] <= row["bootstrap_ci95"][1] and row["t_ci95"] is not None
    assert row["verdict"] == ga.verdict(row["bootstrap_ci95"], +1)
    # the seed mean of the per-seed metrics is the value on all takes
    per = res["architectures"]["frame"]["metrics"]["progress_mae_mid"]
    assert per["value"] == pytest.approx(np.mean(per["per_seed"]))
    c = res["compute"]
    assert c["frame"]["receptive_field"] == 1 and c["dilated"]["receptive_field"] == 64
    assert c["frame"]["parameters"] < c["dilated"]["parameters"] and c["frame"]["ratio_to_dilated"]["ratio"] > 0
    res["meta"]["command"] = "python benchmarks/gesture_arch.py"
    text = ga.page(res)
    assert "not yet: `window`" in text and "dilated - frame" in text and "| frame | 1x1, 1x1, 1x1 | 1 |" in text


def test_a_changed_evaluation_is_refused(ga, runs, tmp_path):
    import shutil

    dirs, test = runs
    bad = {a: tmp_path / a for a in dirs}
    for a in ("dilated", "frame"):
        shutil.copytree(dirs[a], bad[a])
    ev = json.loads((bad["frame"] / "seed1" / "eval.json").read_text())
    ev["progress_mae_mid"] += 0.01
    (bad["frame"] / "seed1" / "eval.json").write_text(json.dumps(ev))
    with pytest.raises(SystemExit, match="frame seed 1"):
        ga.compare(resamples=5, rounds=1, frames=10, runs_dirs=bad, test=test, epochs=2)
