"""Mean/std normalisation statistics (numpy; thesis §3.3: "input and output data is
normalised with respect to the mean and standard deviation of the training data").

* The mean is always per column.
* The std is per column, or *pooled within named layout blocks* (the PFNN idea: all
  columns of one block, e.g. every joint position, share one std so the block keeps its
  internal proportions). The pooled std of a block is ``sqrt(mean over its columns of the
  per-column variances)``, i.e. the spread of the block's values about their own column
  means.
* Constant columns (std <= ``eps * max(1, |mean|)``; for a pooled block, when all its
  columns are constant) get ``std = 1``: their normalised value is then always exactly 0
  and no division by ~0 amplifies noise or produces Inf. This is recorded in the statistics
  (``constant`` mask) so exports can show it.
* A std below :data:`MIN_STD` (1e-12) is refused wherever statistics are built or read:
  dividing by it would overflow float32 for ordinary inputs (a model file with std 1e-38
  turns every input into Inf). :func:`compute_stats` never produces one: such columns are
  constant by the rule above.

:class:`NormStats` is the numpy twin of the torch module ``gfnn.nn.normalize.Normalizer``;
both apply ``(x - mean) / std`` and invert ``y * std + mean`` in float32.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

MIN_STD = 1e-12  # smallest std accepted: (x - mean) / std stays finite in float32 for |x - mean| < 3e26


@dataclass
class NormStats:
    """Per-column ``mean`` and ``std`` (float32 arrays of shape (D,))."""

    mean: np.ndarray
    std: np.ndarray
    pooled: list[str] = field(default_factory=list)  # layout blocks whose std was pooled
    constant: np.ndarray | None = None  # bool (D,): columns found constant (std set to 1)

    def __post_init__(self):
        self.mean = np.ascontiguousarray(self.mean, dtype=np.float32).reshape(-1)
        self.std = np.ascontiguousarray(self.std, dtype=np.float32).reshape(-1)
        if self.mean.shape != self.std.shape:
            raise ValueError(f"mean has shape {self.mean.shape} but std has {self.std.shape}")
        if not (np.isfinite(self.mean).all() and np.isfinite(self.std).all()):
            raise ValueError("normalisation statistics must be finite")
        if (self.std < MIN_STD).any():
            raise ValueError(f"std must be >= {MIN_STD:g} (column {int(np.argmin(self.std))} is {self.std.min():g})")
        if self.constant is None:
            self.constant = np.zeros(self.mean.shape, dtype=bool)
        self.constant = np.asarray(self.constant, dtype=bool).reshape(-1)

    @property
    def size(self) -> int:
        return int(self.mean.shape[0])

    @classmethod
    def identity(cls, size: int) -> NormStats:
        return cls(np.zeros(size, np.float32), np.ones(size, np.float32))

    def is_identity(self) -> bool:
        return bool((self.mean == 0).all() and (self.std == 1).all())

    def apply(self, x: np.ndarray) -> np.ndarray:
        """``(x - mean) / std`` in float32."""
        return (np.asarray(x, dtype=np.float32) - self.mean) / self.std

    def invert(self, y: np.ndarray) -> np.ndarray:
        """``y * std + mean`` in float32."""
        return np.asarray(y, dtype=np.float32) * self.std + self.mean

    def to_dict(self) -> dict:
        """JSON-friendly form (floats as lists; used by export manifests)."""
        return {
            "mean": self.mean.tolist(),
            "std": self.std.tolist(),
            "pooled": list(self.pooled),
            "constant": np.flatnonzero(self.constant).tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> NormStats:
        mean = np.asarray(d["mean"], np.float32)
        const = np.zeros(mean.shape, bool)
        const[np.asarray(d.get("constant", []), dtype=np.int64)] = True
        return cls(mean, np.asarray(d["std"], np.float32), list(d.get("pooled", [])), const)


def compute_stats(
    x: np.ndarray,
    layout=None,
    pooled: Iterable[str] | bool = (),
    eps: float = 1e-6,
) -> NormStats:
    """Normalisation statistics of data ``x`` (N, D), computed in float64.

    ``layout``: a :class:`gfnn.data.FeatureLayout` of D columns (needed for ``pooled``);
    ``pooled``: names of layout blocks whose std is pooled (``True``: every block).
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] < 1:
        raise ValueError(f"x must have shape (N, D) with N >= 1, got {x.shape}")
    if not np.isfinite(x).all():
        r = int(np.flatnonzero(~np.isfinite(x).all(axis=1))[0])
        raise ValueError(f"data row {r} is not finite; clean the data before computing statistics")
    D = x.shape[1]
    mean = x.mean(axis=0)
    var = x.var(axis=0)
    tol = eps * np.maximum(1.0, np.abs(mean))
    const = np.sqrt(var) <= np.maximum(tol, MIN_STD)
    pooled_names: list[str] = []
    if pooled:
        if layout is None:
            raise ValueError("pooled statistics need a feature layout")
        if layout.size != D:
            raise ValueError(f"layout has {layout.size} columns but x has {D}")
        groups = layout.groups(pooled)
        pooled_names = list(layout.block_names) if pooled is True else list(pooled)
        nG = int(groups.max()) + 1
        cnt = np.bincount(groups, minlength=nG)
        gvar = np.bincount(groups, weights=var, minlength=nG) / cnt
        gconst = np.bincount(groups, weights=(~const).astype(float), minlength=nG) == 0
        std = np.sqrt(gvar[groups])
        const = gconst[groups]
    else:
        std = np.sqrt(var)
    std = np.where(const, 1.0, std)
    return NormStats(mean, std, pooled_names, const)
