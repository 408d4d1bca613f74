"""Suite-wide settings: one torch thread (the models in tests are tiny; on a loaded 2-core
machine extra threads make them many times slower, never faster). Shared fixtures: a small
procedural locomotion dataset and a tiny (untrained) locomotion runtime (tests/locomotion,
tests/web)."""

import os

import pytest

os.environ.setdefault("OMP_NUM_THREADS", "1")

try:
    import torch

    torch.set_num_threads(1)
except ImportError:  # pragma: no cover - torch is a core dependency
    pass


@pytest.fixture(scope="session")
def small_data():
    from gfnn.locomotion.dataset import build_dataset

    return build_dataset("synthetic", minutes=0.5, test_minutes=0.25, seed=3)


@pytest.fixture(scope="session")
def tiny_runtime(small_data):
    """A GFNN 3x3 with 8x8 experts wrapped with real statistics, layouts and the
    locomotion gamma, on the numpy runtime (header meta as a model file would carry)."""
    from gfnn.io.modelfile import build_header
    from gfnn.locomotion.dataset import normalization
    from gfnn.locomotion.features import input_layout, output_layout
    from gfnn.locomotion.gamma import locomotion_gamma
    from gfnn.locomotion.train import LocomotionTrainConfig, _idle_example, build_model
    from gfnn.nn.predictor import Predictor
    from gfnn.runtime import RuntimeModel

    d = small_data
    cfg = LocomotionTrainConfig(model="gfnn", hidden=(8, 8), dropout=0.0)
    model = build_model(cfg, d.spec)
    ins, outs = normalization(d.x_train, d.y_train, d.spec)
    meta = {"locomotion": {"spec": d.spec.to_dict(), "skeleton": d.skeleton,
                           "initial_input": _idle_example(d.x_train, d.spec).tolist()}}
    pred = Predictor(model, ins, outs, locomotion_gamma(d.spec), input_layout(d.spec), output_layout(d.spec),
                     meta=meta).eval()
    arrays = {n: t.detach().float().numpy() for n, t in pred.state_dict().items()}
    rt = RuntimeModel(build_header(pred), arrays)
    return rt, pred
