"""Random but complete predictors of every kind, for tests, benchmarks and docs.

``example_predictor(kind, ...)`` returns a :class:`~gfnn.nn.predictor.Predictor` with
random weights (biases too, so bias handling is exercised), non-trivial normalisation
statistics (some columns constant, one pooled block) and a gamma function. Kinds:

* ``"cubic"``   GFNN cubic grid ``grid`` (default 3x4, first dim clamped, second periodic),
  sigmoid gamma on input columns 0..K-1;
* ``"linear"`` / ``"constant"``  the same GFNN baked to ``baked`` sizes (default 5x7);
* ``"external"`` cubic GFNN whose gamma the caller passes;
* ``"minmax"``  cubic GFNN with the minmax gamma on raw columns;
* ``"mann"``    MANN with ``experts`` experts gated on columns 0..2, gating hidden (8, 8)
  (quadruped: 17 gating features and (32, 32), the thesis's Table 4-1 MANN);
* ``"mlp"``.

``quadruped=True`` gives the thesis's Table 4-1 size (210 -> 512 -> 512 -> 351).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

KINDS = ("cubic", "linear", "constant", "external", "minmax", "mann", "mlp")


def example_predictor(
    kind: str = "cubic",
    in_features: int = 6,
    out_features: int = 4,
    hidden: Sequence[int] = (16, 16),
    grid: Sequence[int] = (3, 4),
    periodic: Sequence[bool] | None = None,
    baked: Sequence[int] = (5, 7),
    experts: int = 8,
    activation: str = "relu",
    seed: int = 0,
    quadruped: bool = False,
):
    import torch

    from gfnn.data.layout import FeatureLayout
    from gfnn.nn.bake import bake
    from gfnn.nn.models import GFNN, MANN, MLP
    from gfnn.nn.predictor import Predictor
    from gfnn.runtime.normalize import compute_stats

    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    if quadruped:
        in_features, out_features, hidden = 210, 351, (512, 512)
    grid = tuple(int(n) for n in grid)
    K = len(grid)
    if periodic is None:
        periodic = tuple(k % 2 == 1 for k in range(K))
    if in_features < max(K, 3) + 1:
        raise ValueError("example predictors need in_features > max(K, 3)")
    g = torch.Generator().manual_seed(seed)
    rng = np.random.default_rng(seed)
    torch_state = torch.random.get_rng_state()
    torch.manual_seed(seed)
    try:
        if kind == "mann":
            gating = (list(range(17)), (32, 32)) if quadruped else (list(range(3)), (8, 8))
            model = MANN(in_features, out_features, hidden, experts, gating[0], gating[1], activation)
        elif kind == "mlp":
            model = MLP(in_features, out_features, hidden, activation)
        else:
            model = GFNN(in_features, out_features, hidden, grid, periodic, activation)
    finally:
        torch.random.set_rng_state(torch_state)
    with torch.no_grad():
        for p in model.parameters():
            if p.ndim >= 2:
                p.uniform_(-1.0, 1.0, generator=g).mul_(np.sqrt(3.0 / p.shape[-2]))
            else:
                p.normal_(0.0, 0.1, generator=g)
    if kind in ("linear", "constant"):
        model = bake(model, tuple(baked), kind)
    # training-like data: offsets and scales per column, a constant column, a pooled block
    n = 64
    X = rng.normal(0, 1, (n, in_features)) * rng.uniform(0.5, 3, in_features) + rng.uniform(-2, 2, in_features)
    X[:, -1] = 1.5  # constant column: std -> 1
    Y = rng.normal(0, 1, (n, out_features)) * rng.uniform(0.5, 3, out_features) + rng.uniform(-2, 2, out_features)
    nc = K if kind not in ("mann", "mlp") else (17 if quadruped else 3)
    lay_in = FeatureLayout([("control", nc), ("body", in_features - 1 - nc), ("bias", 1)])
    lay_out = FeatureLayout([("pose", out_features - 1), ("phase", 1)]) if out_features > 1 else None
    si = compute_stats(X, lay_in, pooled=["body"])
    so = compute_stats(Y)
    gamma = None
    if kind in ("cubic", "linear", "constant"):
        gamma = {"name": "sigmoid", "params": {"columns": list(range(K))}}
    elif kind == "minmax":
        lo = X[:, :K].min(axis=0)
        hi = X[:, :K].max(axis=0)
        gamma = {"name": "minmax", "params": {"columns": list(range(K)), "lo": lo.tolist(), "hi": hi.tolist()}}
    pred = Predictor(model, si, so, gamma, lay_in, lay_out, meta={"example": kind, "seed": seed})
    pred.example_inputs = X.astype(np.float32)
    return pred.eval()
