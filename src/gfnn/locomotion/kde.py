"""Dataset restructuring by inverse density, thesis eq. 4.4-4.5 (lines 2258-2312).

1. A Gaussian kernel density estimate ``KDE(gamma)`` of the examples' grid coordinates
   (eq. 4.4): one 2-D normal per example with the covariance of all the points scaled by
   Scott's factor ``H = T^(-1/6)`` (``scipy.stats.gaussian_kde(..., bw_method="scott")``:
   factor ``n^(-1/(d+4))``, the same for d = 2).
2. Per-example probabilities ``P_t = (1 / KDE(gamma_t)) / sum_i 1 / KDE(gamma_i)`` (eq. 4.5).
3. ``N`` examples (default 30 000) drawn with replacement according to ``P``.

The thesis reports keeping "close to 10 000 distinct examples" of ~28 000 (about 36 %; its
own "75 % discarded" a line later would leave ~7 000, so the thesis is inconsistent here);
:func:`restructure` returns the fraction kept as ``distinct_fraction``. The draw is seeded
by the data seed, not the model seed: every model seed trains on the same restructured set.

Cost: the density is evaluated at every example, ``O(T^2)`` kernel evaluations
(28 000^2 = 7.8e8, ~10-30 s on one core). ``max_fit`` fits the KDE on a seeded random
subset when T is larger (the density changes little; the bandwidth then follows the
subset's size by Scott's rule, recorded in the result).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Restructured", "kde_fit", "inverse_density_probabilities", "restructure",
           "density_on_grid"]


@dataclass
class Restructured:
    """Result of :func:`restructure`: ``indices`` (N,) into the original examples."""

    indices: np.ndarray
    probabilities: np.ndarray      # (T,) eq. 4.5
    density: np.ndarray            # (T,) KDE(gamma_t)
    bandwidth_factor: float        # Scott's factor of the fitted KDE
    n_fit: int                     # examples the KDE was fitted on
    n_original: int
    n_distinct: int

    @property
    def distinct_fraction(self) -> float:
        """Fraction of the original examples that appear at least once."""
        return self.n_distinct / max(self.n_original, 1)

    def summary(self) -> dict:
        return {"n_original": self.n_original, "n_restructured": int(len(self.indices)),
                "n_distinct": self.n_distinct, "distinct_fraction": self.distinct_fraction,
                "bandwidth_factor": self.bandwidth_factor, "n_fit": self.n_fit,
                "max_over_min_probability": float(self.probabilities.max() / max(self.probabilities.min(), 1e-300))}


def _points(gamma: np.ndarray) -> np.ndarray:
    g = np.asarray(gamma, dtype=np.float64)
    if g.ndim != 2 or g.shape[0] < 3:
        raise ValueError(f"gamma must have shape (T >= 3, K), got {g.shape}")
    if not np.isfinite(g).all():
        raise ValueError("gamma contains NaN or Inf")
    return g


def kde_fit(gamma: np.ndarray, max_fit: int | None = None, seed: int = 0):
    """``scipy.stats.gaussian_kde`` on ``gamma`` (T, K) with Scott's rule (eq. 4.4).

    Degenerate (singular covariance) data, e.g. every example at the same speed, gets a
    tiny isotropic jitter added to the *fit* points only, so the KDE exists.
    """
    from scipy.stats import gaussian_kde

    g = _points(gamma)
    if max_fit is not None and len(g) > max_fit:
        rng = np.random.default_rng(seed)
        g = g[np.sort(rng.choice(len(g), size=int(max_fit), replace=False))]
    try:
        return gaussian_kde(g.T, bw_method="scott")
    except np.linalg.LinAlgError:
        rng = np.random.default_rng(seed + 1)
        return gaussian_kde((g + rng.normal(0.0, 1e-4, g.shape)).T, bw_method="scott")


def inverse_density_probabilities(density: np.ndarray) -> np.ndarray:
    """Eq. 4.5: ``P_t = (1 / KDE_t) / sum_i (1 / KDE_i)``."""
    d = np.asarray(density, dtype=np.float64)
    if (d <= 0).any() or not np.isfinite(d).all():
        # far-out points can underflow to 0: give them the smallest positive density seen
        pos = d[(d > 0) & np.isfinite(d)]
        floor = pos.min() if pos.size else 1.0
        d = np.where((d > 0) & np.isfinite(d), d, floor)
    inv = 1.0 / d
    return inv / inv.sum()


def restructure(gamma: np.ndarray, n: int = 30_000, seed: int = 0, max_fit: int | None = 40_000
                ) -> Restructured:
    """Resample ``n`` example indices by inverse KDE density (eq. 4.4-4.5), seeded."""
    g = _points(gamma)
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    kde = kde_fit(g, max_fit, seed)
    dens = kde(g.T)
    p = inverse_density_probabilities(dens)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x4DE]))
    idx = rng.choice(len(g), size=int(n), replace=True, p=p)
    return Restructured(idx.astype(np.int64), p, dens, float(kde.factor), int(kde.n), len(g),
                        int(np.unique(idx).size))


def density_on_grid(gamma: np.ndarray, resolution: int = 64, max_fit: int | None = 20_000,
                    seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """KDE of ``gamma`` (T, 2) on a ``resolution``^2 grid of [0, 1]^2 (fig. 4-5):
    ``(g1 (R,), g2 (R,), density (R, R) indexed [g2, g1])``."""
    kde = kde_fit(gamma, max_fit, seed)
    a = (np.arange(resolution) + 0.5) / resolution
    G1, G2 = np.meshgrid(a, a, indexing="xy")
    d = kde(np.stack([G1.ravel(), G2.ravel()])).reshape(resolution, resolution)
    return a, a, d
