"""Closest points of two segments, eq. 5.12's pose difference and the block outcome."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gfnn.sword.geometry import (BodyVolume, bones, closest_points, pose_difference, strike_outcomes,
                                 triangle_area)
from gfnn.sword.take import Strike

coord = st.floats(-100, 100, allow_nan=False, allow_infinity=False)
point = st.tuples(coord, coord, coord).map(np.array)


def _brute(p1, q1, p2, q2, n=801):
    s = np.linspace(0, 1, n)
    a = p1 + (q1 - p1) * s[:, None]
    b = p2 + (q2 - p2) * s[:, None]
    d = np.linalg.norm(a[:, None] - b[None], axis=-1)
    return d.min()


@settings(max_examples=150, deadline=None)
@given(point, point, point, point)
def test_closest_points_match_a_dense_search(p1, q1, p2, q2):
    c1, c2, d = closest_points(p1, q1, p2, q2)
    # the points lie on their segments and realise the distance
    assert np.isclose(np.linalg.norm(c1 - c2), d)
    for c, a, b in ((c1, p1, q1), (c2, p2, q2)):
        ab = b - a
        t = 0.0 if ab @ ab < 1e-12 else float((c - a) @ ab / (ab @ ab))
        assert -1e-9 <= t <= 1 + 1e-9
        assert np.allclose(a + t * ab, c, atol=1e-6)
    # never farther than a fine grid search, and not closer than the truth (grid step bound)
    brute = _brute(p1, q1, p2, q2)
    step = (np.linalg.norm(q1 - p1) + np.linalg.norm(q2 - p2)) / 800
    # a segment shorter than sqrt(_EPS) = 1e-6 is taken as its start point, off by its length
    # (hypothesis found one of 1.2e-7 against a point on its far end)
    assert d <= brute + 1e-7 + 1e-6
    assert d >= brute - step - 1e-7


def test_closest_points_special_cases_and_batching():
    # crossing segments meet; parallel ones keep their offset; a point against a segment
    p1, q1 = np.array([-1.0, 0, 0]), np.array([1.0, 0, 0])
    p2, q2 = np.array([0.0, -1, 2]), np.array([0.0, 1, 2])
    c1, c2, d = closest_points(p1, q1, p2, q2)
    assert np.allclose(c1, [0, 0, 0]) and np.allclose(c2, [0, 0, 2]) and np.isclose(d, 2)
    assert np.isclose(closest_points(p1, q1, p1 + [0, 3, 0], q1 + [0, 3, 0])[2], 3)
    assert np.isclose(closest_points(p1, p1, p2, q2)[2], np.linalg.norm([1, 0, 2]))
    rng = np.random.default_rng(0)
    a = rng.normal(size=(4, 7, 3, 3))
    b = rng.normal(size=(4, 7, 3, 3))
    batched = closest_points(a[..., 0, :], a[..., 1, :], b[..., 0, :], b[..., 1, :])[2]
    single = np.array([[closest_points(a[i, j, 0], a[i, j, 1], b[i, j, 0], b[i, j, 1])[2] for j in range(7)]
                       for i in range(4)])
    assert np.allclose(batched, single)


def test_triangle_area():
    assert np.isclose(triangle_area([0, 0, 0], [2, 0, 0], [0, 3, 0]), 3.0)
    assert np.isclose(triangle_area([1, 1, 1], [2, 2, 2], [3, 3, 3]), 0.0)


PARENTS = np.array([-1, 0, 1, 2, 1, 4])


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000))
def test_pose_difference_properties(seed):
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(5, 6, 3)) * 30
    q = p + rng.normal(size=p.shape) * 5
    d = pose_difference(p, q, PARENTS)
    assert d.shape == (5,) and (d >= 0).all()
    assert np.allclose(pose_difference(p, p, PARENTS), 0)
    assert np.allclose(pose_difference(q, p, PARENTS), d)                       # symmetric
    shift = rng.normal(size=3) * 100
    assert np.allclose(pose_difference(p + shift, q + shift, PARENTS), d)       # translation invariant
    assert np.allclose(pose_difference(2 * p, 2 * q, PARENTS), 4 * d)            # an area: scales with length^2
    per = pose_difference(p, q, PARENTS, per_bone=True)
    assert per.shape == (5, 5) and np.allclose(per.sum(-1), d)
    # one bone moved, the others exact: only that bone's term is non-zero
    r = p.copy()
    r[:, 3] += 10.0
    per = pose_difference(p, r, PARENTS, per_bone=True)
    moved = list(bones(PARENTS)[:, 1]).index(3)
    assert (per[:, moved] > 0).all() and np.allclose(np.delete(per, moved, axis=1), 0)


def test_pose_difference_of_a_translated_bone_is_its_swept_area():
    # a bone of length L shifted by a perpendicular distance h sweeps a rectangle L x h: the
    # four triangles around the centroid cover it exactly
    p = np.array([[0.0, 0, 0], [0, 10, 0]])
    q = p + [4.0, 0, 0]
    assert np.isclose(pose_difference(p, q, np.array([-1, 0])), 40.0)


def _line_take_arrays(T=40):
    # torso along y at the origin, head above; the player's blade sweeps in along -z
    pos = np.zeros((T, 3, 3))
    pos[:, 1, 1] = 140.0
    pos[:, 2, 1] = 175.0
    return pos


def test_strike_outcomes_hit_block_miss():
    vol = BodyVolume(0, 1, 2, radius_cm=15.0)
    T = 40
    pos = _line_take_arrays(T)
    z = np.linspace(120, -10, T)                          # the blade comes straight at the chest
    ph = np.stack([np.full(T, -40.0), np.full(T, 120.0), z], 1)
    pt = np.stack([np.full(T, 40.0), np.full(T, 120.0), z], 1)
    strikes = [Strike(0, 0, 5, 35)]
    far_h = np.tile([[100.0, 0, 300]], (T, 1))
    far_t = far_h + [0, 10, 0]
    assert strike_outcomes(pos, far_h, far_t, ph, pt, strikes, vol) == ["hit"]
    # a guard blade across the path at z = 50 is touched before the body is reached
    gh = np.tile([[0.0, 60, 50]], (T, 1))
    gt = np.tile([[0.0, 180, 50]], (T, 1))
    assert strike_outcomes(pos, gh, gt, ph, pt, strikes, vol) == ["blocked"]
    # a strike that stops at z = 80 reaches nothing
    zs = np.linspace(120, 80, T)
    ph2, pt2 = ph.copy(), pt.copy()
    ph2[:, 2] = pt2[:, 2] = zs
    assert strike_outcomes(pos, far_h, far_t, ph2, pt2, strikes, vol) == ["miss"]
    # untracked player frames count as neither
    ph3 = np.full_like(ph, np.nan)
    assert strike_outcomes(pos, gh, gt, ph3, ph3, strikes, vol) == ["miss"]


def test_body_volume_needs_named_joints():
    with pytest.raises(ValueError, match="Hips"):
        BodyVolume.from_names(["Root", "Neck", "Head"])
