"""Problems of the synthetic evaluation (thesis §3.3, eq. 3.15-3.16, figs. 3-5 and 3-13).

Pure numpy: the test functions, their sampling regions, uniform and stratified sampling
and the stored datasets (one ``.npz`` per problem and seed under
``benchmarks/data/synthetic/``, so every run of the comparison sees the same points).

Readings of the text (see ``docs/results/synthetic.md``):

* Rosenbrock is printed ``(1 - x^2) + 100 (y - x^2)^2``; we use the standard
  ``(1 - x)^2 + 100 (y - x^2)^2``. Region from fig. 3-7's axes: x in [-2, 2], y in [-1, 3].
* Ackley (eq. 3.15) is the standard a = 20, b = 0.2, c = 2 pi function
  (``sqrt((x^2 + y^2) / 50) == 0.2 sqrt((x^2 + y^2) / 2)``). The regions are not printed;
  we fix [-5, 5]^2 (one sinusoid period per cell of the 10 x 10 stratification of
  fig. 3-13, and "whole hills without data" at 160 training points) and [-1, 1]^2 for the
  small region (the central dip and its four neighbouring bumps: "less noisy but highly
  nonlinear").
* Stratified sampling, eq. 3.16, with S_x = (M_x - m_x) / Q_x (the text writes N_x): the
  region is cut into Q_x x Q_y cells and V points are drawn uniformly in each.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gfnn.fsutil import atomic_path

Region = tuple[tuple[float, float], tuple[float, float]]


def rosenbrock(x, y):
    """Standard Rosenbrock function (1 - x)^2 + 100 (y - x^2)^2 (Rosenbrock 1960)."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    return (1.0 - x) ** 2 + 100.0 * (y - x * x) ** 2


def ackley(x, y):
    """Ackley function, eq. 3.15: -20 exp(-sqrt((x^2+y^2)/50)) - exp((cos 2pi x + cos 2pi y)/2) + e + 20."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    r = np.sqrt((x * x + y * y) / 50.0)
    c = (np.cos(2 * np.pi * x) + np.cos(2 * np.pi * y)) / 2.0
    return -20.0 * np.exp(-r) - np.exp(c) + np.e + 20.0


@dataclass(frozen=True)
class Problem:
    """One regression problem: a function, its region, and how points are drawn.

    ``sampling`` is ``"uniform"`` (``n_samples`` points, the first ``train_fraction``
    for training) or ``"stratified"`` (eq. 3.16: ``cells`` = (Q_x, Q_y), per cell
    ``per_cell_train`` training and ``per_cell_test`` test points).
    """

    name: str
    fn: Callable
    region: Region
    sampling: str = "uniform"
    n_samples: int = 200
    train_fraction: float = 0.8
    cells: tuple[int, int] = (10, 10)
    per_cell_train: int = 12
    per_cell_test: int = 3
    formula: str = ""


PROBLEMS: dict[str, Problem] = {
    "rosenbrock": Problem(
        "rosenbrock", rosenbrock, ((-2.0, 2.0), (-1.0, 3.0)),
        formula="(1 - x)^2 + 100 (y - x^2)^2",
    ),
    "ackley": Problem("ackley", ackley, ((-5.0, 5.0), (-5.0, 5.0)), formula="eq. 3.15"),
    "ackley_small": Problem("ackley_small", ackley, ((-1.0, 1.0), (-1.0, 1.0)), formula="eq. 3.15"),
    "ackley_revised": Problem(
        "ackley_revised", ackley, ((-5.0, 5.0), (-5.0, 5.0)), sampling="stratified",
        formula="eq. 3.15",
    ),
}


def check_region(region) -> Region:
    try:
        (x0, x1), (y0, y1) = region
    except (TypeError, ValueError):
        raise ValueError(f"region must be ((x_min, x_max), (y_min, y_max)), got {region!r}") from None
    x0, x1, y0, y1 = float(x0), float(x1), float(y0), float(y1)
    if not (x1 > x0 and y1 > y0):
        raise ValueError(f"region bounds must increase, got {region!r}")
    return ((x0, x1), (y0, y1))


def sample_uniform(region, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points uniform in the rectangle, shape (n, 2)."""
    (x0, x1), (y0, y1) = check_region(region)
    u = rng.random((n, 2))
    return np.stack([x0 + u[:, 0] * (x1 - x0), y0 + u[:, 1] * (y1 - y0)], axis=1)


def sample_stratified(region, cells: Sequence[int], per_cell: int, rng: np.random.Generator) -> np.ndarray:
    """Eq. 3.16: ``per_cell`` (V) uniform points in each of Q_x x Q_y cells, shape (Q_x Q_y V, 2).

    Point j of cell (i_x, i_y) (1-based) is ``m + (i - r) S`` with r ~ U(0, 1)^2 and
    ``S = (M - m) / Q`` (the text's N_x is Q_x). Points are ordered cell by cell.
    """
    (x0, x1), (y0, y1) = check_region(region)
    qx, qy = (int(c) for c in cells)
    sx, sy = (x1 - x0) / qx, (y1 - y0) / qy
    ix, iy = np.meshgrid(np.arange(1, qx + 1), np.arange(1, qy + 1), indexing="ij")
    ix = np.repeat(ix.reshape(-1), per_cell)
    iy = np.repeat(iy.reshape(-1), per_cell)
    r = rng.random((ix.size, 2))
    return np.stack([x0 + (ix - r[:, 0]) * sx, y0 + (iy - r[:, 1]) * sy], axis=1)


def make_dataset(problem: Problem, seed: int) -> dict[str, np.ndarray]:
    """Draw a problem's train/test split for ``seed`` (float64 arrays x (n, 2), y (n,))."""
    rng = np.random.default_rng([int(seed), 3_3])
    if problem.sampling == "uniform":
        pts = sample_uniform(problem.region, problem.n_samples, rng)
        n_train = int(round(problem.train_fraction * problem.n_samples))
        x_train, x_test = pts[:n_train], pts[n_train:]
    elif problem.sampling == "stratified":
        v = problem.per_cell_train + problem.per_cell_test
        pts = sample_stratified(problem.region, problem.cells, v, rng)
        cell = np.arange(pts.shape[0]) % v  # position inside its cell: a random draw already
        x_train, x_test = pts[cell < problem.per_cell_train], pts[cell >= problem.per_cell_train]
    else:
        raise ValueError(f"problem {problem.name!r}: sampling must be 'uniform' or 'stratified', got {problem.sampling!r}")
    return {
        "x_train": x_train,
        "y_train": problem.fn(x_train[:, 0], x_train[:, 1]),
        "x_test": x_test,
        "y_test": problem.fn(x_test[:, 0], x_test[:, 1]),
    }


def dataset_path(root: Path | str, name: str, seed: int) -> Path:
    return Path(root) / f"{name}_seed{int(seed)}.npz"


def save_dataset(path: Path | str, data: dict[str, np.ndarray]) -> None:
    """Atomic ``.npz`` write (float64 arrays; no pickle)."""
    with atomic_path(path, suffix=".npz") as tmp:
        np.savez_compressed(tmp, **{k: np.asarray(v, dtype=np.float64) for k, v in data.items()})


def load_dataset(path: Path | str) -> dict[str, np.ndarray]:
    path = Path(path)
    with np.load(path, allow_pickle=False) as z:
        missing = {"x_train", "y_train", "x_test", "y_test"} - set(z.files)
        if missing:
            raise ValueError(f"{path}: dataset lacks arrays {sorted(missing)}")
        return {k: z[k] for k in ("x_train", "y_train", "x_test", "y_test")}


def stored_dataset(problem: Problem, seed: int, root: Path | str | None) -> dict[str, np.ndarray]:
    """The stored dataset of (problem, seed) under ``root``; generated and stored if absent.

    A stored file is checked against the function (its y must equal fn(x)): a file from an
    older function definition raises rather than silently mixing definitions.
    """
    if root is None:
        return make_dataset(problem, seed)
    path = dataset_path(root, problem.name, seed)
    if path.exists():
        data = load_dataset(path)
        for part in ("train", "test"):
            x, y = data[f"x_{part}"], data[f"y_{part}"]
            if not np.allclose(problem.fn(x[:, 0], x[:, 1]), y, rtol=1e-12, atol=1e-9):
                raise ValueError(f"{path}: y_{part} does not match {problem.name}'s function")
        return data
    data = make_dataset(problem, seed)
    save_dataset(path, data)
    return data


def dense_grid(region, n: int = 200) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An n x n grid over the region (edges included): returns xs (n,), ys (n,), pts (n*n, 2)
    with pts in C order over (x index, y index)."""
    (x0, x1), (y0, y1) = check_region(region)
    xs, ys = np.linspace(x0, x1, n), np.linspace(y0, y1, n)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    return xs, ys, np.stack([gx.reshape(-1), gy.reshape(-1)], axis=1)
