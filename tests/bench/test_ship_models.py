"""benchmarks/ship_fight_models.py copies models faithfully (gesture exact, sword float16) and the
shipped default models, when present, load and run."""

from __future__ import annotations

import numpy as np
import pytest

from gfnn.gesture.model import GestureNetConfig
from gfnn.gesture.procedural import generate_dataset
from gfnn.gesture.runtime import load_gesture_model
from gfnn.gesture.train import GestureTrainConfig, train_gesture


def test_ship_gesture_and_sword(bench_script, tmp_path, monkeypatch):
    ship = bench_script("ship_fight_models")
    monkeypatch.setattr(ship, "DEST", tmp_path / "models")
    (tmp_path / "models").mkdir()
    _, _, gpath = train_gesture(generate_dataset(1, 1, 6.0), None, GestureNetConfig(hidden=(4, 4)),
                                GestureTrainConfig(epochs=1, sequence_frames=300, progress=False),
                                out_dir=tmp_path / "g")
    from gfnn.runtime import load_runtime
    from gfnn.sword.features import take_examples
    from gfnn.sword.procedural import generate_dataset as sword_takes
    from gfnn.sword.train import SwordTrainConfig, train_sword

    takes = sword_takes(0, 2, 4.0)
    run = train_sword(SwordTrainConfig(hidden=(8, 8), grid=(2, 2, 2), steps=10, progress=False, val_every=0,
                                       checkpoint_every=0, log_every=5), takes[:1], tmp_path / "s")
    out_g = ship.ship_gesture(gpath)
    out_s = ship.ship_sword(tmp_path / "s" / "model.json")
    a, b = load_gesture_model(gpath), load_gesture_model(out_g)
    assert all(np.array_equal(x, y) for x, y in zip(a.weights, b.weights))
    from gfnn.io.modelfile import model_paths, sha256_file

    assert b.meta["shipped_from"]["sha256"] == sha256_file(model_paths(gpath)[1])   # the source's weights
    x, _, _ = take_examples(takes[1])
    y0 = load_runtime(tmp_path / "s" / "model.json").predict(x[:8])
    y1 = load_runtime(out_s).predict(x[:8])
    assert np.allclose(y0, y1, rtol=2e-2, atol=2e-2 * np.abs(y0).max())
    assert run["steps"] == 10


def test_shipped_default_models_load():
    from gfnn.interaction.cli import DEFAULT_GESTURE, DEFAULT_SWORD

    if not DEFAULT_GESTURE.exists() or not DEFAULT_SWORD.exists():
        pytest.skip("default fight models not shipped in this checkout")
    from gfnn.runtime import load_runtime

    g = load_gesture_model(DEFAULT_GESTURE)
    s = load_runtime(DEFAULT_SWORD)
    assert g.config["labels"][-1] == "none" and s.in_features == 197 and s.out_features == 300
