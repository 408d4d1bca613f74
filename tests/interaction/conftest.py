"""Tiny models for the fight tests, trained in seconds inside fixtures (not good models:
they only have to run the whole framework end to end)."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(scope="session")
def fight_models(tmp_path_factory):
    """``(gesture_model_path, sword_model_path)``: a recogniser trained for a few epochs on
    three 40 s procedural takes and a 2 x 2 x 2 GFNN defence model trained 200 steps on two
    12 s generated defence takes."""
    from gfnn.gesture.model import GestureNetConfig
    from gfnn.gesture.procedural import generate_dataset as gesture_dataset
    from gfnn.gesture.train import GestureTrainConfig, train_gesture
    from gfnn.sword.procedural import generate_defence_take
    from gfnn.sword.train import SwordTrainConfig, train_sword

    root = tmp_path_factory.mktemp("fight_models")
    recs = gesture_dataset(7, 3, 40.0)
    _, _, gpath = train_gesture(recs, None, GestureNetConfig(hidden=(16, 16), dropout=0.0),
                                GestureTrainConfig(epochs=15, batch_sequences=8, sequence_frames=600, lr=1e-2,
                                                   progress=False, checkpoint_every_epochs=1000),
                                out_dir=root / "gesture")
    takes = [generate_defence_take(np.random.default_rng([3, i]), 12.0, name=f"d{i}") for i in range(2)]
    run = train_sword(SwordTrainConfig(hidden=(8, 8), grid=(2, 2, 2), steps=200, batch_size=32, lr=1e-3, l2=0.0,
                                       dropout=0.0, log_every=100, val_every=0, checkpoint_every=1000,
                                       progress=False), takes, root / "sword")
    return gpath, root / "sword" / "model.json"
