"""Eq. 4.1-4.3 values, torch == numpy, the registry round trip and the direction axis."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from gfnn.grid import grid_weights
from gfnn.locomotion.features import LocomotionSpec, future_columns, input_layout
from gfnn.locomotion.gamma import (LocomotionGamma, expert_angles, grid_coordinates, locomotion_gamma,
                                   velocity_direction)
from gfnn.runtime.gamma import gamma_from_spec, registered_gammas


def _row(future):
    x = np.zeros((1, input_layout().size), np.float32)
    x[0, future_columns()] = np.asarray(future, np.float32).ravel()
    return x


def test_straight_line_speed_and_direction():
    v = 150.0
    r = np.stack([np.arange(6) * 4 * v / 24, np.zeros(6)], 1)      # (forward, left)
    V, A = velocity_direction(r)
    assert V == pytest.approx(v)
    assert A == pytest.approx(0.0, abs=1e-6)
    np.testing.assert_allclose(grid_coordinates(V, A), [0.5, 0.5])


def test_eq_4_1_sums_segment_lengths_over_the_time_span():
    # a right angle: 3 segments forward of 10 cm then 2 to the left of 10 cm: 50 cm in 20 frames
    r = np.array([[0, 0], [10, 0], [20, 0], [30, 0], [30, 10], [30, 20]], float)
    V, A = velocity_direction(r)
    assert V == pytest.approx(50.0 / (20 / 24.0))
    assert A == pytest.approx(math.atan2(20, 30), abs=1e-4)


@pytest.mark.parametrize("end,gamma1", [((0, 100), 0.75), ((0, -100), 0.25), ((-100, 1e-9), 1.0),
                                        ((-100, -1e-9), 0.0), ((100, 100), 0.625)])
def test_direction_gamma_values(end, gamma1):
    r = np.linspace([0.0, 0.0], end, 6)
    V, A = velocity_direction(r)
    assert grid_coordinates(V, A)[0] == pytest.approx(gamma1, abs=1e-5)  # eps = 1e-3 cm of eq. 4.2


def test_velocity_is_clamped_at_vmax_and_vmax_is_configurable():
    r = np.stack([np.arange(6) * 4 * 600 / 24, np.zeros(6)], 1)
    V, A = velocity_direction(r)
    assert grid_coordinates(V, A)[1] == 1.0
    assert grid_coordinates(V, A, v_max=1200)[1] == pytest.approx(0.5)


def test_standing_still_is_straight_ahead_even_with_signed_zeros():
    for z in (0.0, -0.0):
        r = np.full((6, 2), z)
        V, A = velocity_direction(r)
        assert V == 0.0 and A == pytest.approx(0.0, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-400, 400), min_size=10, max_size=10))
def test_numpy_and_torch_twins_agree_and_stay_in_the_unit_square(vals):
    fut = np.concatenate([[0.0, 0.0], vals])
    x = _row(fut)
    g = locomotion_gamma()
    a = g.numpy(x, None)
    b = g.torch(torch.from_numpy(x), None).numpy()
    np.testing.assert_allclose(a, b, atol=1e-5)
    assert ((a >= 0) & (a <= 1)).all()


@settings(max_examples=30, deadline=None)
@given(st.floats(-2.5, 2.5), st.floats(30, 280))
def test_rotating_the_trajectory_shifts_the_direction(phi, speed):
    r = np.stack([np.arange(6) * 4 * speed / 24, np.zeros(6)], 1)
    c, s = math.cos(phi), math.sin(phi)
    rr = r @ np.array([[c, s], [-s, c]])
    V, A = velocity_direction(rr)
    assert A == pytest.approx(phi, abs=1e-4)
    assert V == pytest.approx(speed, rel=1e-6)


def test_registered_and_round_trips_through_its_spec():
    assert "locomotion" in registered_gammas()
    g = locomotion_gamma(v_max=250.0)
    spec = g.spec()
    assert spec["module"] == "gfnn.locomotion.gamma"
    h = gamma_from_spec(spec)
    assert isinstance(h, LocomotionGamma) and h == g and h.v_max == 250.0
    with pytest.raises(ValueError):
        LocomotionGamma([1, 2, 3])
    with pytest.raises(ValueError):
        LocomotionGamma([0, 1, 2, 3], v_max=0.0)


def test_direction_axis_knots_clamped_vs_periodic():
    np.testing.assert_allclose(expert_angles(3, periodic=False), [-math.pi, 0.0, math.pi])
    np.testing.assert_allclose(expert_angles(3, periodic=True), [-math.pi, -math.pi / 3, math.pi / 3])


def test_clamped_axis_puts_straight_ahead_on_one_expert_periodic_splits_it():
    # gamma of straight-ahead locomotion at half VMax
    g = np.array([[0.5, 0.5]])
    w_clamped = grid_weights(g, (3, 3), (False, False)).reshape(3, 3)
    assert w_clamped[1, 1] == pytest.approx(1.0)             # the middle expert alone
    w_periodic = grid_weights(g, (3, 3), (True, False)).reshape(3, 3)
    dirw = w_periodic.sum(axis=1)                               # weight per direction expert
    np.testing.assert_allclose(dirw, [-1 / 8, 9 / 16, 9 / 16], atol=1e-6)
    # and a full left turn (A = +pi) is a different expert from a full right one when clamped
    left = grid_weights(np.array([[1.0, 0.2]]), (3, 3), (False, False)).reshape(3, 3).sum(1)
    right = grid_weights(np.array([[0.0, 0.2]]), (3, 3), (False, False)).reshape(3, 3).sum(1)
    np.testing.assert_allclose(left, [0, 0, 1], atol=1e-9)
    np.testing.assert_allclose(right, [1, 0, 0], atol=1e-9)


def test_gamma_of_the_training_data_uses_the_future_columns(small_data):
    s = LocomotionSpec()
    assert len(future_columns(s)) == 12
    g = locomotion_gamma(s).numpy(small_data.x_train, None)
    fut = small_data.x_train[:, future_columns(s)].reshape(-1, 6, 2)
    np.testing.assert_allclose(fut[:, 0], 0.0, atol=1e-6)     # r^t_0 is the current point
    V, A = velocity_direction(fut)
    np.testing.assert_allclose(g, grid_coordinates(V, A), atol=1e-5)
    # the columns themselves, from the thesis's layout rather than from future_columns: the input
    # starts with 12 trajectory points (6 past, then 6 future), two numbers each, point-major
    assert future_columns(s) == list(range(12, 24))
    # a planted future: straight ahead-left at 45 deg, 150 cm/s (25 cm per 4-frame sample), only
    # in those columns; the past points and the rest of the row are left as the data had them
    x = small_data.x_train[:1].copy()
    k = np.arange(6)[:, None]
    x[0, 12:24] = (k * 25.0 * np.array([np.cos(np.pi / 4), np.sin(np.pi / 4)])).ravel()
    np.testing.assert_allclose(locomotion_gamma(s).numpy(x, None)[0], [0.625, 0.5], atol=1e-3)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 1), st.floats(0, 1)), min_size=1, max_size=60),
       st.lists(st.tuples(st.floats(-0.5, 1.5), st.floats(0, 1)), min_size=1, max_size=20))
def test_support_clamp_keeps_supported_rows_and_bounds_the_rest(data, queries):
    from gfnn.locomotion.gamma import clamp_to_support, gamma_support

    g = np.asarray(data, np.float64)
    sup = gamma_support(g)
    assert sum(sup["examples_per_band"]) == len(g)
    assert all(a <= b for a, b in zip(sup["lo"], sup["hi"]))
    q = np.asarray(queries, np.float32)
    c = clamp_to_support(q, sup)
    assert np.array_equal(c[:, 1], q[:, 1])                     # speed coordinate untouched
    lo = np.interp(q[:, 1], sup["speed_centres"], sup["lo"])
    hi = np.interp(q[:, 1], sup["speed_centres"], sup["hi"])
    assert np.all(c[:, 0] >= lo - 1e-6) and np.all(c[:, 0] <= hi + 1e-6)
    inside = (q[:, 0] >= lo) & (q[:, 0] <= hi)
    assert np.array_equal(c[inside, 0], q[inside, 0])           # supported rows unchanged
    # the data's own rows at band centres are inside their band's range
    band = np.clip((g[:, 1] * 10).astype(int), 0, 9)
    assert np.all(g[:, 0] >= np.asarray(sup["lo"])[band]) and np.all(g[:, 0] <= np.asarray(sup["hi"])[band])


def test_support_fills_empty_bands_from_the_nearest_and_rejects_bad_input():
    from gfnn.locomotion.gamma import gamma_support

    sup = gamma_support(np.array([[0.4, 0.05], [0.6, 0.05], [0.49, 0.95], [0.51, 0.95]]))
    assert sup["examples_per_band"] == [2, 0, 0, 0, 0, 0, 0, 0, 0, 2]
    assert sup["lo"][:5] == [0.4] * 5 and sup["hi"][:5] == [0.6] * 5
    assert sup["lo"][5:] == [0.49] * 5 and sup["hi"][5:] == [0.51] * 5
    with pytest.raises(ValueError, match="shape"):
        gamma_support(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="finite"):
        gamma_support(np.full((2, 2), np.nan))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-400, 400, width=32), min_size=12, max_size=12))
def test_single_row_fast_path_equals_the_batched_path(vals):
    g = locomotion_gamma()
    x = _row(np.asarray(vals).reshape(6, 2))
    one = g.numpy(x, None)
    batch = g.numpy(np.concatenate([x, x]), None)
    assert one.shape == (1, 2) and one.dtype == np.float32
    assert np.allclose(one[0], batch[0], atol=1e-6) and np.allclose(batch[0], batch[1])


def _twins_on_one_row(g, vals):
    """numpy one-row, numpy batched and torch values of gamma ``g`` for the future
    trajectory ``[0, 0, *vals]`` (checked equal and inside the unit square), with eq. 4.1's V
    and eq. 4.2's A of that row."""
    x = _row(np.concatenate([[0.0, 0.0], vals]))
    a = g.numpy(x, None)
    b = g.torch(torch.from_numpy(x), None).numpy()
    c = g.numpy(np.concatenate([x, x]), None)[:1]
    np.testing.assert_allclose(a, b, atol=1e-5)
    np.testing.assert_allclose(a, c, atol=1e-6)
    assert ((a >= 0) & (a <= 1)).all()
    V, A = velocity_direction(np.asarray(np.concatenate([[0.0, 0.0], vals]), np.float32).reshape(6, 2))
    return a, float(V), float(A)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-400, 400, width=32), min_size=10, max_size=10), st.floats(0.2, 3.0))
def test_narrowed_direction_axis_numpy_torch_and_one_row_agree(vals, a_max):
    a, _, A = _twins_on_one_row(locomotion_gamma(a_max=a_max), vals)
    assert a[0, 0] == pytest.approx(min(max(0.5 + A / (2 * a_max), 0.0), 1.0), abs=1e-5)


def test_direction_span_pi_is_eq_4_3_and_round_trips():
    x = _row(np.stack([np.arange(6) * 10.0, np.arange(6) * 7.0], 1))
    assert np.array_equal(locomotion_gamma(a_max=math.pi).numpy(x, None), locomotion_gamma().numpy(x, None))
    assert "a_max" not in locomotion_gamma().params()           # eq. 4.3 files unchanged
    g = locomotion_gamma(a_max=1.0)
    h = gamma_from_spec(g.spec())
    assert h.a_max == 1.0 and np.array_equal(h.numpy(x, None), g.numpy(x, None))
    with pytest.raises(ValueError, match="a_max"):
        locomotion_gamma(a_max=4.0)


def test_fitted_axes_follow_the_data_quantiles_with_rounding():
    from gfnn.locomotion.gamma import fitted_axes

    rows = []
    for speed, ang in [(50.0, 0.2), (120.0, -0.5), (333.0, 0.05), (80.0, 1.0)] * 25:
        r = np.stack([np.arange(6) * 4 * speed / 24, np.zeros(6)], 1)
        c, s = math.cos(ang), math.sin(ang)
        rows.append(_row(r @ np.array([[c, s], [-s, c]]))[0])
    ax = fitted_axes(np.stack(rows), quantile=1.0)
    assert ax["v_max"] == 340.0                                  # 333 rounded up to 10 cm/s
    assert ax["a_max"] == pytest.approx(math.radians(60.0))      # 57.3 deg rounded up to 5 deg
    wide = np.stack([_row(np.stack([-np.arange(6) * 10.0, np.zeros(6) + 1e-3], 1))[0]])
    assert fitted_axes(wide)["a_max"] == math.pi                 # turning round: the full axis


_ENV = {"v": [15.0, 45.0, 75.0, 105.0, 285.0], "a": [math.pi, 2.0, 0.6, 0.4, 0.25]}


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-400, 400, width=32), min_size=10, max_size=10))
def test_direction_envelope_numpy_torch_and_one_row_agree_with_the_formula(vals):
    from gfnn.locomotion.gamma import envelope_at

    a, V, A = _twins_on_one_row(locomotion_gamma(a_envelope=_ENV), vals)
    span = float(envelope_at(V, _ENV))
    assert min(_ENV["a"]) <= span <= max(_ENV["a"])
    assert a[0, 0] == pytest.approx(min(max(0.5 + A / (2 * span), 0.0), 1.0), abs=1e-5)
    assert a[0, 1] == pytest.approx(min(V / 300.0, 1.0), abs=1e-5)


def test_direction_envelope_is_linear_between_knots_constant_beyond_and_round_trips():
    from gfnn.locomotion.gamma import envelope_at

    assert envelope_at([0.0, 15.0, 30.0, 285.0, 999.0], _ENV).tolist() == pytest.approx(
        [math.pi, math.pi, (math.pi + 2.0) / 2, 0.25, 0.25])
    # a flat envelope at pi is eq. 4.3
    x = _row(np.stack([np.arange(6) * 10.0, np.arange(6) * 7.0], 1))
    flat = locomotion_gamma(a_envelope={"v": [0.0, 300.0], "a": [math.pi, math.pi]})
    np.testing.assert_allclose(flat.numpy(x, None), locomotion_gamma().numpy(x, None), atol=1e-7)
    g = locomotion_gamma(a_envelope=_ENV)
    h = gamma_from_spec(g.spec())
    assert h.a_envelope["a"] == _ENV["a"] and np.array_equal(h.numpy(x, None), g.numpy(x, None))
    assert "a_envelope" not in locomotion_gamma().params()      # eq. 4.3 files unchanged
    for bad, msg in (({"v": [1.0, 1.0], "a": [1.0, 1.0]}, "must increase"), ({"v": [1.0], "a": [0.0]}, "spans"),
                     ({"v": [1.0, 2.0], "a": [1.0]}, "one length"), ({"a": [1.0]}, "'v'"),
                     ({"v": [float("nan")], "a": [1.0]}, "non-finite")):
        with pytest.raises(ValueError, match=msg):
            locomotion_gamma(a_envelope=bad)


def test_fitted_envelope_takes_the_quantile_per_speed_band_with_rounding_and_fills_empty_bands():
    from gfnn.locomotion.gamma import fitted_envelope

    rows = []
    for speed, ang in [(20.0, 1.5), (20.0, -0.3), (140.0, 0.2), (140.0, -0.1), (290.0, 0.01)] * 10:
        r = np.stack([np.arange(6) * 4 * speed / 24, np.zeros(6)], 1)
        c, s = math.cos(ang), math.sin(ang)
        rows.append(_row(r @ np.array([[c, s], [-s, c]]))[0])
    env = fitted_envelope(np.stack(rows), quantile=1.0)
    deg = [round(math.degrees(a), 6) for a in env["a"]]
    assert env["v"] == pytest.approx([15.0 + 30.0 * b for b in range(10)])
    assert deg[0] == 90.0                       # 85.9 deg rounded up to 5 deg
    assert deg[4] == 15.0                       # 11.5 deg at 140 cm/s
    assert deg[9] == 5.0                        # 0.6 deg floored at 5 deg
    assert deg[1] == 90.0 and deg[2] == 90.0    # empty bands: the nearest band (lower on a tie)
    assert deg[3] == 15.0 and deg[5] == 15.0 and deg[7] == 5.0
    assert env["rows_per_band"][0] == 20 and sum(env["rows_per_band"]) == 50
    g = locomotion_gamma(a_envelope=env).numpy(np.stack(rows), None)
    assert g[:, 0].min() >= 0.0 and g[:, 0].max() <= 1.0
    # the widest turn of the slow band sits near (not past) the outer column: 0.5 + 1.5 / pi
    assert g[:, 0].max() == pytest.approx(0.5 + 1.5 / math.pi, abs=1e-4)


def test_check_support_validates_the_support_format():
    from gfnn.locomotion.gamma import check_support, gamma_support

    sup = gamma_support(np.array([[0.4, 0.05], [0.6, 0.5], [0.5, 0.95]]), bands=4)
    assert check_support(sup)["lo"] == sup["lo"]
    for bad, msg in (({"lo": [0.1]}, "numeric"), ({**sup, "hi": sup["hi"][:2]}, "one length"),
                     ({**sup, "lo": [float("nan")] * 4}, "non-finite"), ({**sup, "lo": [0.9] * 4}, "lo <= hi"),
                     ({**sup, "speed_centres": sup["speed_centres"][::-1]}, "'speed_centres' must increase")):
        with pytest.raises(ValueError, match=msg):
            check_support(bad)
