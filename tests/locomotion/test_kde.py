"""KDE restructuring (eq. 4.4-4.5) flattens a toy density."""

from __future__ import annotations

import numpy as np
import pytest

from gfnn.locomotion.kde import density_on_grid, inverse_density_probabilities, kde_fit, restructure


def _toy(n=3000, seed=0):
    """90 % in a tight cluster at (0.5, 0.15) (straight, slow), 10 % uniform over [0, 1]^2."""
    rng = np.random.default_rng(seed)
    k = int(0.9 * n)
    dense = rng.normal([0.5, 0.15], [0.04, 0.04], (k, 2))
    sparse = rng.uniform(0, 1, (n - k, 2))
    return np.clip(np.concatenate([dense, sparse]), 0, 1)


def test_probabilities_are_inverse_density_and_sum_to_one():
    g = _toy(800)
    r = restructure(g, n=2000, seed=1)
    np.testing.assert_allclose(r.probabilities.sum(), 1.0)
    prod = r.probabilities * r.density
    np.testing.assert_allclose(prod, prod[0], rtol=1e-9)      # P_t * KDE_t constant (eq. 4.5)
    assert len(r.indices) == 2000 and r.indices.max() < 800


def test_scott_bandwidth_factor():
    g = _toy(1000)
    assert kde_fit(g).factor == pytest.approx(1000 ** (-1 / 6))     # H = T^(-1/6) for d = 2


def test_restructuring_flattens_the_density():
    g = _toy(3000)
    r = restructure(g, n=6000, seed=0)
    new = g[r.indices]

    def in_cluster(p):
        return (np.linalg.norm((p - [0.5, 0.15]) / 0.08, axis=1) < 1).mean()

    assert in_cluster(g) > 0.7
    assert in_cluster(new) < 0.4                    # most draws now come from the sparse region

    def spread(p):
        h, _, _ = np.histogram2d(p[:, 0], p[:, 1], bins=5, range=[[0, 1], [0, 1]])
        return h.std() / h.mean()

    assert spread(new) < 0.5 * spread(g)
    # distinct examples kept: a fraction, and the thesis-style summary reports it
    assert 0.05 < r.distinct_fraction < 0.9
    s = r.summary()
    assert s["n_distinct"] == len(np.unique(r.indices)) and s["n_restructured"] == 6000


def test_seeded_and_deterministic():
    g = _toy(500)
    a, b = restructure(g, 1000, seed=4), restructure(g, 1000, seed=4)
    np.testing.assert_array_equal(a.indices, b.indices)
    assert not np.array_equal(a.indices, restructure(g, 1000, seed=5).indices)


def test_zero_density_points_and_degenerate_data():
    p = inverse_density_probabilities(np.array([1.0, 0.0, 2.0]))
    assert np.isfinite(p).all() and p.sum() == pytest.approx(1.0)
    # eq. 4.5 with the zero density floored at the smallest positive one (1.0): weights 1, 1, 1/2
    np.testing.assert_allclose(p, np.array([1.0, 1.0, 0.5]) / 2.5)
    flat = np.column_stack([np.linspace(0, 1, 50), np.zeros(50)])    # singular covariance
    r = restructure(flat, 100)
    assert np.isfinite(r.probabilities).all()
    with pytest.raises(ValueError):
        restructure(np.array([[0.1, np.nan], [0.2, 0.3], [0.3, 0.3]]))


def test_density_grid_is_indexed_by_velocity_then_direction():
    a, b, d = density_on_grid(_toy(400), resolution=16)
    assert d.shape == (16, 16) and (d > 0).all()
    np.testing.assert_allclose(a, (np.arange(16) + 0.5) / 16)
    # the toy's cluster sits at direction 0.5, velocity 0.15: rows are velocity, columns direction
    i, j = np.unravel_index(np.argmax(d), d.shape)
    assert abs(b[i] - 0.15) < 0.07 and abs(a[j] - 0.5) < 0.07
    # a density: about 1 when summed over the unit square (a little mass lies outside it)
    assert 0.8 < d.sum() / 16 ** 2 < 1.05
