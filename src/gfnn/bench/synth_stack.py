"""Many small GFNN/MLP trainings as one vectorised run (the synthetic benchmark's engine).

The models of thesis §3.3 are tiny (2 -> ~30 -> ~30 -> 1), so a step of batch 32 costs
mostly interpreter and kernel-launch overhead. :func:`train_stack` therefore trains ``R``
*independent* replicas of one architecture at once: every parameter gets a leading replica
dimension and each layer is one batched matmul. Nothing is shared between replicas:

* each replica has its own training data, normalisation, gamma mapping, initialisation
  (``torch.manual_seed(init_seed)`` then the library's ``GFNN``/``MLP`` constructor, so
  the start is exactly that of a single model) and its own batch stream (:class:`BatchStream`);
* the loss is the sum over replicas of each replica's mean squared error, so replica r's
  gradient is exactly the gradient of its own loss, and Adam (thesis app. A) is
  element-wise, so the update of every replica is that of an independent run.

``tests/bench/test_synthetic.py`` checks that a replica trained in a stack equals the same
model trained alone with ``gfnn.GFNN`` and ``torch.optim.Adam``.

Layer algebra (thesis eq. 3.7, exact "outputs" blending of :mod:`gfnn.nn.blend`): with
dense grid weights ``wd`` (B, E) precomputed once per training point (they depend on the
input only), a layer is ``y = sum_e wd_e (h W_e + b_e)``; stacked, ``W`` is stored as
(R, D_in, E D_out) so ``h W`` for all experts is one ``bmm``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from gfnn.grid import grid_weights

GAMMA_MAPS = ("sigmoid", "minmax")


@dataclass(frozen=True)
class Normaliser:
    """Training-set statistics (thesis §3.3: inputs and outputs normalised by the training
    mean and std) plus the training min/max for the min-max gamma mapping."""

    x_mean: np.ndarray
    x_std: np.ndarray
    y_mean: float
    y_std: float
    x_min: np.ndarray
    x_max: np.ndarray

    @classmethod
    def fit(cls, x: np.ndarray, y: np.ndarray) -> "Normaliser":
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        sx = x.std(axis=0)
        sy = float(y.std())
        if np.any(sx <= 0) or sy <= 0:
            raise ValueError("training inputs and outputs must not be constant")
        return cls(x.mean(axis=0), sx, float(y.mean()), sy, x.min(axis=0), x.max(axis=0))

    def x(self, x):
        return (np.asarray(x, dtype=np.float64) - self.x_mean) / self.x_std

    def y(self, y):
        return (np.asarray(y, dtype=np.float64) - self.y_mean) / self.y_std

    def y_inverse(self, yn):
        return np.asarray(yn, dtype=np.float64) * self.y_std + self.y_mean

    def gamma(self, x, mapping: str = "sigmoid") -> np.ndarray:
        """Grid coordinates of raw inputs: ``sigmoid(normalised x)`` (thesis §3.3) or
        ``"minmax"``: (x - train min) / (train max - train min) (clamped by the grid)."""
        if mapping == "sigmoid":
            return 1.0 / (1.0 + np.exp(-self.x(x)))
        if mapping == "minmax":
            return (np.asarray(x, dtype=np.float64) - self.x_min) / (self.x_max - self.x_min)
        raise ValueError(f"gamma mapping must be one of {GAMMA_MAPS}, got {mapping!r}")


class BatchStream:
    """Minibatch indices of one run: consecutive chunks of a stream of random permutations
    of the training set (every point once per epoch; batches may straddle epochs)."""

    def __init__(self, n: int, batch: int, seed: int):
        if batch > n:
            raise ValueError(f"batch {batch} is larger than the training set ({n})")
        self.n, self.batch = int(n), int(batch)
        self.rng = np.random.default_rng([int(seed), 7_7])
        self.buf = np.empty(0, dtype=np.int64)

    def take(self, steps: int) -> np.ndarray:
        need = steps * self.batch
        parts = [self.buf]
        have = self.buf.size
        while have < need:
            p = self.rng.permutation(self.n)
            parts.append(p)
            have += p.size
        buf = np.concatenate(parts)
        out, self.buf = buf[:need], buf[need:]
        return out.reshape(steps, self.batch)


@dataclass
class Replica:
    """One independent run inside a stack."""

    x_train: np.ndarray  # (N, 2) raw inputs
    y_train: np.ndarray  # (N,) raw outputs
    gamma_map: str = "sigmoid"
    init_seed: int = 0
    batch_seed: int = 0
    tag: dict | None = None  # free metadata (problem, seed, ...)

    def __post_init__(self):
        self.norm = Normaliser.fit(self.x_train, self.y_train)


def build_model(grid_sizes: Sequence[int], hidden: Sequence[int], init_seed: int, dtype=torch.float32):
    """The library model of one replica, freshly initialised from ``init_seed``.

    A grid of only singleton dimensions is the MLP baseline (Table 3-1, 1 x 1)."""
    from gfnn.nn.models import GFNN, MLP

    torch.manual_seed(int(init_seed))
    if math.prod(grid_sizes) == 1:
        return MLP(2, 1, hidden, activation="relu", dtype=dtype)
    return GFNN(2, 1, hidden, tuple(grid_sizes), False, activation="relu", dtype=dtype)


def model_inputs(model, x_raw: np.ndarray, norm: Normaliser, gamma_map: str, dtype=torch.float32):
    xn = torch.as_tensor(norm.x(x_raw), dtype=dtype)
    g = torch.as_tensor(norm.gamma(x_raw, gamma_map), dtype=dtype)
    return xn, g


@torch.no_grad()
def predict(model, x_raw: np.ndarray, norm: Normaliser, gamma_map: str, chunk: int = 20_000) -> np.ndarray:
    """Raw-unit predictions of a trained replica model at raw inputs (n, 2) -> (n,)."""
    from gfnn.nn.models import MLP

    model.eval()
    dtype = model.layers[0].weight.dtype
    out = []
    for s in range(0, x_raw.shape[0], chunk):
        xn, g = model_inputs(model, x_raw[s : s + chunk], norm, gamma_map, dtype)
        yn = model(xn) if isinstance(model, MLP) else model(xn, g)
        out.append(yn[:, 0].double().numpy())
    return norm.y_inverse(np.concatenate(out))


def train_stack(
    replicas: Sequence[Replica],
    grid_sizes: Sequence[int],
    hidden: Sequence[int],
    steps: int = 100_000,
    batch: int = 32,
    lr: float = 1e-3,
    dtype: torch.dtype = torch.float32,
    chunk: int = 250,
    progress: Callable[[int], None] | None = None,
    compile: bool = False,
) -> tuple[list, dict]:
    """Train every replica (same architecture, same training-set size) with Adam on MSE.

    Returns the trained library models (``GFNN`` cubic or ``MLP``, one per replica, in
    order) and info: ``seconds`` (wall time of the whole stack), ``final_train_mse``
    (normalised units, per replica, on the full training set).

    ``compile=True`` runs the training step's forward/backward through ``torch.compile``
    (the same algebra, fused by inductor; worth it for 100 000 steps on a CPU, a few minutes
    of compilation per architecture).
    """
    R = len(replicas)
    if R == 0:
        raise ValueError("train_stack needs at least one replica")
    N = replicas[0].x_train.shape[0]
    if any(r.x_train.shape != (N, 2) or r.y_train.shape != (N,) for r in replicas):
        raise ValueError("all replicas of a stack need training sets of the same size (N, 2) / (N,)")
    grid_sizes = tuple(int(g) for g in grid_sizes)
    E = math.prod(grid_sizes)
    dims = (2, *[int(h) for h in hidden], 1)
    L = len(dims) - 1

    models = [build_model(grid_sizes, hidden, r.init_seed, dtype) for r in replicas]
    # stacked parameters: W (R, I, E*O) with columns expert-major, b (R, E, O)
    Ws, bs = [], []
    for l in range(L):
        W = torch.stack([m.layers[l].weight.detach().permute(1, 0, 2).reshape(dims[l], E * dims[l + 1]) for m in models])
        b = torch.stack([m.layers[l].bias.detach() for m in models])
        Ws.append(W.clone().requires_grad_(True))
        bs.append(b.clone().requires_grad_(True))
    opt = torch.optim.Adam([*Ws, *bs], lr=lr, fused=True)

    X = torch.stack([torch.as_tensor(r.norm.x(r.x_train), dtype=dtype) for r in replicas])  # (R, N, 2)
    Y = torch.stack([torch.as_tensor(r.norm.y(r.y_train), dtype=dtype) for r in replicas])[..., None]
    if E > 1:
        WD = torch.stack(
            [
                torch.as_tensor(grid_weights(r.norm.gamma(r.x_train, r.gamma_map), grid_sizes, False), dtype=dtype)
                for r in replicas
            ]
        )  # (R, N, E)
    streams = [BatchStream(N, batch, r.batch_seed) for r in replicas]
    ar = torch.arange(R)[None, :, None]

    def forward(x, wd):
        h = x
        for l in range(L):
            O = dims[l + 1]
            if E == 1:
                h = torch.baddbmm(bs[l], h, Ws[l])
            else:
                yo = torch.bmm(h, Ws[l]).view(R, -1, E, O)
                h = (yo * wd[..., None]).sum(2) + torch.bmm(wd, bs[l])
            if l < L - 1:
                h = torch.relu(h)
        return h

    def batch_loss(x, wd, y):
        return (forward(x, wd) - y).square().mean(dim=(1, 2)).sum()

    step_loss = torch.compile(batch_loss, dynamic=False) if compile else batch_loss
    t0 = time.perf_counter()
    done = 0
    while done < steps:
        k = min(chunk, steps - done)
        idx = torch.from_numpy(np.stack([s.take(k) for s in streams], axis=1))  # (k, R, B)
        xc, yc = X[ar, idx], Y[ar, idx]  # (k, R, B, .)
        wc = WD[ar, idx] if E > 1 else None
        for j in range(k):
            loss = step_loss(xc[j], wc[j] if wc is not None else None, yc[j])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        done += k
        if progress is not None:
            progress(done)
    seconds = time.perf_counter() - t0

    with torch.no_grad():
        final = forward(X, WD if E > 1 else None)
        mse = (final - Y).square().mean(dim=(1, 2)).tolist()
        for r, m in enumerate(models):
            for l in range(L):
                I, O = dims[l], dims[l + 1]
                m.layers[l].weight.copy_(Ws[l][r].reshape(I, E, O).permute(1, 0, 2))
                m.layers[l].bias.copy_(bs[l][r])
            m.eval()
    return models, {"seconds": seconds, "final_train_mse": mse, "replicas": R}
