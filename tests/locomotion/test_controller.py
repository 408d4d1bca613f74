"""Controller: conventions (oracle replay), NaN-proof control, divergence detection, BVH."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gfnn.locomotion.controller import (Control, ControllerConfig, ControlWarning, Controller, DivergenceError,
                                        RandomStick, Stick, frames_to_motion, save_rollout_bvh)


class Oracle:
    """Returns the data's y for consecutive frames and records the inputs it is given."""

    def __init__(self, y):
        self.y, self.k, self.seen = y, 0, []

    def predict(self, x):
        self.seen.append(np.asarray(x, np.float64))
        out = self.y[self.k]
        self.k += 1
        return out


def test_oracle_replay_reproduces_the_clip_and_its_inputs(small_data):
    """With the blend off, a model that outputs the data's y makes the controller rebuild
    the data's root path, facing, joints and - once its own history is full - the data's
    input vectors: every frame-of-reference convention of features and runtime agrees."""
    d = small_data
    sel = d.clip_train == 0
    x, y, t = d.x_train[sel].astype(np.float64), d.y_train[sel].astype(np.float64), d.frame_train[sel]
    from gfnn.locomotion.dataset import load_clips
    from gfnn.locomotion.features import character_frames

    clips, _, spec, _, skel = load_clips("synthetic", minutes=0.5, test_minutes=0.25, seed=3)
    g = next(iter(clips.values())).global_positions()
    root, yaw = character_frames(g, spec)
    k0, n = 100, 60
    oracle = Oracle(y[k0:k0 + n])
    c = Controller(oracle, spec, initial_input=x[k0], skeleton=skel,
                   config=ControllerConfig(blend_pos=0.0, blend_dir=0.0, diverge_bone_ratio=(0.0, 1e9)),
                   root=root[t[k0]], yaw=float(yaw[t[k0]]))
    c.joint_pos = g[t[k0]].copy()             # world joints of the start frame
    frames = c.rollout(None, n)
    T = t[k0] + 1 + np.arange(n)
    np.testing.assert_allclose(np.stack([f.root for f in frames]), root[T], atol=1e-3)
    np.testing.assert_allclose(np.unwrap([f.yaw for f in frames]), yaw[T], atol=1e-6)
    np.testing.assert_allclose(np.stack([f.joint_positions for f in frames]), g[T], atol=1e-3)
    seen = np.stack(oracle.seen)
    full = spec.past_frames + 1
    np.testing.assert_allclose(seen[full:], x[k0 + full:k0 + n], atol=2e-3)


def _assert_finite(frames):
    for f in frames:
        assert np.isfinite(f.joint_positions).all() and np.isfinite(f.joint_rotations).all()
        assert np.isfinite(f.root).all() and math.isfinite(f.yaw)


bad = st.sampled_from([float("nan"), float("inf"), -float("inf"), 1e30, -1e30, 1e7])
num = st.floats(-10, 10) | bad
speeds = st.floats(-500, 2000) | bad


@settings(max_examples=10, deadline=None)
@given(st.lists(st.tuples(num, speeds), min_size=1, max_size=6))
def test_never_emits_nan_under_nan_or_absurd_control(tiny_runtime, controls):
    rt, _ = tiny_runtime
    c = Controller(rt)
    frames = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for d, v in controls:
            frames += c.rollout(Control(d, v), 5)
    _assert_finite(frames)
    assert all(0.0 <= f.control.speed <= c.config.max_speed for f in frames)
    assert all(-math.pi <= f.control.direction < math.pi for f in frames)


def test_bad_control_is_ignored_or_clamped_with_a_warning(tiny_runtime):
    rt, _ = tiny_runtime
    c = Controller(rt)
    c.step(Control(0.3, 100.0))
    with pytest.warns(ControlWarning, match="direction"):
        f = c.step(Control(float("nan"), 120.0))
    assert f.control.direction == pytest.approx(0.3) and f.control.speed == 120.0
    with pytest.warns(ControlWarning, match="clamped"):
        f = c.step(Control(0.1, 1e9))
    assert f.control.speed == c.config.max_speed
    with pytest.warns(ControlWarning, match="not finite"):
        f = c.step(Control(0.1, float("inf")))
    assert f.control.speed == c.config.max_speed      # previous speed kept
    assert c.report.control_ignored == 2 and c.report.control_clamped == 1


class Exploding:
    """A model that behaves (copies a fixed sane output) until frame k, then returns junk."""

    def __init__(self, rt, k, junk, until=10**9):
        self.rt, self.k, self.n, self.junk, self.until = rt, k, 0, junk, until
        self.header = rt.header

    def predict(self, x):
        self.n += 1
        y = self.rt.predict(x)
        if self.k < self.n <= self.until:
            return self.junk(y)
        return y


@pytest.mark.parametrize("junk,reason", [(lambda y: np.full_like(y, np.nan), "non_finite"),
                                         (lambda y: y * 1e4, "root_speed")])
def test_divergence_is_detected_reported_and_never_leaks(tiny_runtime, junk, reason):
    rt, _ = tiny_runtime
    m = Exploding(rt, 10, junk)
    c = Controller(m)
    with pytest.warns(RuntimeWarning, match="diverged at frame 10"):
        frames = c.rollout(Stick(0.0, 100.0), 20)
    _assert_finite(frames)
    assert c.report.diverged and c.report.first_divergence == 10 and c.report.rejected == 10
    assert c.report.reasons == {reason: 10}, c.report.reasons
    assert [f.diverged for f in frames] == [False] * 10 + [True] * 10
    np.testing.assert_array_equal(frames[-1].joint_positions, frames[9].joint_positions)
    c2 = Controller(Exploding(rt, 3, junk), config=ControllerConfig(on_divergence="raise"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")   # raising, it must not also warn that it holds the pose
        with pytest.raises(DivergenceError, match="diverged at frame 3"):
            c2.rollout(Stick(0.0, 100.0), 10)


def _set_block(name, value):
    """Junk that sets one output block (the rest stays the model's sane output)."""
    from gfnn.locomotion.features import output_layout

    sl = output_layout().slice(name)

    def junk(y):
        y = np.array(y, copy=True)
        y[..., sl] = value
        return y
    return junk


@pytest.mark.parametrize("field,block,value,reason", [("diverge_turn_rate", "root_turn", 1.0, "turn_rate"),
                                                      ("diverge_future_cm", "traj_pos", 5e3, "future")])
def test_opt_in_turn_and_future_bounds(tiny_runtime, field, block, value, reason):
    """Finite garbage in the turn or the predicted future passes the default check (the
    protocol's setting: the bounds are off) and is rejected when its bound is set."""
    rt, _ = tiny_runtime
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        off = Controller(Exploding(rt, 4, _set_block(block, value), until=6))
        off.rollout(Stick(0.0, 100.0), 6)
        on = Controller(Exploding(rt, 4, _set_block(block, value), until=6),
                        config=ControllerConfig(**{field: {"diverge_turn_rate": 4 * math.pi,
                                                           "diverge_future_cm": 1000.0}[field]}))
        frames = on.rollout(Stick(0.0, 100.0), 6)
    assert reason not in off.report.reasons
    assert on.report.reasons.get(reason) == 2 and on.report.first_divergence == 4, on.report.reasons
    _assert_finite(frames)
    assert [f.diverged for f in frames] == [False] * 4 + [True] * 2


def test_recovery_after_consecutive_rejections(tiny_runtime):
    rt, _ = tiny_runtime
    m = Exploding(rt, 5, lambda y: np.full_like(y, np.nan), until=25)
    c = Controller(m, config=ControllerConfig(recover_after=6, diverge_bone_ratio=(0.0, 1e9)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        frames = c.rollout(Stick(0.0, 80.0), 40)
    _assert_finite(frames)
    assert c.report.rejected == 20 and c.report.recoveries == 3
    assert not any(f.diverged for f in frames[25:])


def test_bone_check_uses_the_median_ratio(tiny_runtime):
    rt, _ = tiny_runtime
    from gfnn.locomotion.features import output_layout

    lay = output_layout()

    class Collapse:
        header = rt.header

        def __init__(self, scale):
            self.scale = scale

        def predict(self, x):
            y = np.asarray(rt.predict(x), np.float64).copy()
            y[lay.slice("joint_pos")] *= self.scale      # shrink the whole skeleton
            return y

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = Controller(Collapse(0.05), config=ControllerConfig(joint_blend=1.0))
        c.rollout(Stick(0.0, 0.0), 3)
        assert c.report.reasons.get("bone_length") == 3
        c = Controller(Collapse(1.0), config=ControllerConfig(joint_blend=1.0))
        c.rollout(Stick(0.0, 0.0), 3)
        assert "bone_length" not in c.report.reasons


def test_stick_moves_the_root_along_the_predicted_displacement(small_data, tiny_runtime):
    """The root moves by m rotated by the current yaw: a model predicting a constant
    forward step moves the character along its facing, whatever the start yaw."""
    rt, _ = tiny_runtime
    from gfnn.locomotion.features import output_layout

    class Forward:
        header = rt.header

        def predict(self, x):
            y = np.asarray(rt.predict(x), np.float64).copy()
            lay = output_layout()
            y[lay.slice("root_disp")] = [5.0, 0.0]
            y[lay.slice("root_turn")] = 0.0
            return y

    for yaw0 in (0.0, math.pi / 2, -2.0):
        c = Controller(Forward(), yaw=yaw0, config=ControllerConfig(diverge_bone_ratio=(0.0, 1e9)))
        frames = c.rollout(Stick(yaw0, 120.0), 10)
        r = frames[-1].root
        np.testing.assert_allclose(r, [50 * math.sin(yaw0), 0.0, 50 * math.cos(yaw0)], atol=1e-6)


def test_random_stick_stream_and_bvh(tiny_runtime, tmp_path):
    rt, _ = tiny_runtime
    c = Controller(rt, config=ControllerConfig(diverge_bone_ratio=(0.0, 1e9)))
    gen = c.stream(RandomStick(seed=1), frames=30)
    frames = list(gen)
    assert len(frames) == 30 and frames[-1].index == 30
    _assert_finite(frames)
    assert frames[0].gamma is not None and frames[0].gamma.shape == (2,)
    m = frames_to_motion(frames, c.skeleton)
    assert m.num_frames == 30 and m.num_joints == 27
    np.testing.assert_allclose(m.global_positions()[:, 0], np.stack([f.joint_positions[0] for f in frames]),
                               atol=1e-6)
    p = save_rollout_bvh(frames, c.skeleton, tmp_path / "r.bvh")
    from gfnn.motion import load_bvh

    assert load_bvh(p).num_frames == 30


def test_optional_turn_limit_follows_the_data_envelope(tiny_runtime, small_data):
    from gfnn.locomotion.train import turn_envelope

    rt, _ = tiny_runtime
    env = turn_envelope(small_data.y_train, small_data.spec)
    r = np.asarray(env["max_turn_rad_s"])
    assert (np.diff(r) <= 1e-12).all() and r[0] > 0                 # non-increasing, positive
    header = {**rt.header, "meta": {**rt.header["meta"],
                                    "locomotion": {**rt.header["meta"]["locomotion"], "turn_envelope": env}}}

    class WithEnvelope:
        def __init__(self):
            self.header = header

        def predict(self, x):
            return rt.predict(x)

    with pytest.raises(ValueError, match="turn_envelope"):
        Controller(rt, config=ControllerConfig(limit_turn=True))
    cfg = ControllerConfig(limit_turn=True, diverge_bone_ratio=(0.0, 1e9))
    c = Controller(WithEnvelope(), config=cfg)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        dirs = []
        for _ in range(10):
            c.step(Control(math.pi - 0.01, 250.0))          # reversal requested
            dirs.append(c.desired_direction)
    steps = np.abs(np.diff(np.r_[0.0, dirs]))
    lim = c.max_turn_rate(0.0) / 24.0
    assert (steps <= lim + 1e-9).all() and dirs[-1] < math.pi - 0.02
    free = Controller(WithEnvelope(), config=ControllerConfig(diverge_bone_ratio=(0.0, 1e9)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        free.step(Control(math.pi - 0.01, 250.0))
    assert free.desired_direction == pytest.approx(math.pi - 0.01)


def test_optional_acceleration_limit(tiny_runtime):
    rt, _ = tiny_runtime
    header = {**rt.header, "meta": {**rt.header["meta"], "locomotion": {
        **rt.header["meta"]["locomotion"], "acceleration_limit_cm_s2": 240.0}}}

    class WithLimit:
        def __init__(self):
            self.header = header

        def predict(self, x):
            return rt.predict(x)

    c = Controller(WithLimit(), config=ControllerConfig(limit_accel=True, diverge_bone_ratio=(0.0, 1e9)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sp = []
        for _ in range(6):
            c.step(Control(0.0, 300.0))
            sp.append(c.desired_speed)
    np.testing.assert_allclose(sp, 10.0 * np.arange(1, 7))          # 240 cm/s^2 / 24 fps
    with pytest.raises(ValueError, match="acceleration"):
        Controller(rt, config=ControllerConfig(limit_accel=True))


def test_standstill_start_test_reports_the_reached_speed_per_request(tiny_runtime):
    from gfnn.locomotion.controller import Controller
    from gfnn.locomotion.evaluate import start_test

    rt, _ = tiny_runtime
    c = Controller(rt)
    r = start_test(c, speeds=(0, 150), seconds=1.0, tail_s=0.5)
    assert set(r["reached_cm_s"]) == {"0", "150"} and r["seconds"] == 1.0
    assert all(np.isfinite(v) and v >= 0 for v in r["reached_cm_s"].values())
    assert c.skeleton is not None and set(r["glide_fraction"]) == {"0", "150"}   # gliding per request
    assert all(0.0 <= v <= 1.0 for v in r["glide_fraction"].values())
    # the test restarts from the start pose for every request: same request, same answer
    assert start_test(c, speeds=(150,), seconds=1.0, tail_s=0.5)["reached_cm_s"]["150"] == r["reached_cm_s"]["150"]
    # the reached speed is the root's measured speed, not the request: a model scripted to walk
    # at 60 cm/s whatever it is asked reaches 60 under every request
    model = _Scripted(rt, c.spec)
    model.speed = 60.0
    lenient = dict(diverge_bone_ratio=(0.0, 1e9), diverge_joint_radius=1e9, diverge_root_speed=1e9)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        got = start_test(Controller(model, config=ControllerConfig(**lenient)), speeds=(0, 150), seconds=1.0,
                         tail_s=0.5)["reached_cm_s"]
    assert got == pytest.approx({"0": 60.0, "150": 60.0}, rel=1e-3)


def test_gamma_clamp_keeps_the_grid_coordinate_inside_the_data_support(tiny_runtime, small_data):
    from gfnn.locomotion.controller import Controller, ControllerConfig, RandomStick
    from gfnn.locomotion.gamma import gamma_support, locomotion_gamma

    rt, _ = tiny_runtime
    with pytest.raises(ValueError, match="gamma_support"):
        Controller(rt, config=ControllerConfig(clamp_gamma=True))
    sup = gamma_support(locomotion_gamma(small_data.spec).numpy(small_data.x_train, None))
    sup = {**sup, "lo": [0.45] * 10, "hi": [0.55] * 10}          # a narrow support, to be binding
    c = Controller(rt, config=ControllerConfig(clamp_gamma=True), gamma_support=sup)
    free = Controller(rt)
    stick = RandomStick(1, hold_s=(0.3, 0.6))
    g_c, g_f = [], []
    for _ in range(96):
        g_c.append(c.step(stick).gamma)
    stick = RandomStick(1, hold_s=(0.3, 0.6))
    for _ in range(96):
        g_f.append(free.step(stick).gamma)
    g_c, g_f = np.array(g_c), np.array(g_f)
    assert np.all((g_c[:, 0] >= 0.45 - 1e-6) & (g_c[:, 0] <= 0.55 + 1e-6))
    assert ((g_f[:, 0] < 0.45) | (g_f[:, 0] > 0.55)).any()       # the unclamped controller leaves it

    class Spy:  # the model must be *run* on the clamped gamma, not just report it
        def __init__(self, rt):
            self.rt, self.header, self.gamma_fn, self.seen = rt, rt.header, rt.gamma_fn, []

        def predict(self, x, gamma=None):
            self.seen.append(None if gamma is None else np.array(gamma))
            self.raw.append(np.asarray(self.gamma_fn.numpy(np.asarray(x, np.float32)[None], None))[0])
            return self.rt.predict(x, gamma)

    spy = Spy(rt)
    spy.raw = []   # the grid coordinate the model's own gamma function gives each frame's input
    c2 = Controller(spy, config=ControllerConfig(clamp_gamma=True), gamma_support=sup)
    stick = RandomStick(1, hold_s=(0.3, 0.6))
    frames = [c2.step(stick) for _ in range(48)]
    assert all(g is not None for g in spy.seen)
    assert not all(f.diverged for f in frames)
    assert all(np.allclose(g, f.gamma) for g, f in zip(spy.seen, frames) if not f.diverged)
    seen, raw = np.array(spy.seen), np.array(spy.raw)
    assert ((raw[:, 0] < 0.45) | (raw[:, 0] > 0.55)).any()            # the clamp was binding
    # and what the model ran on is the raw coordinate clipped into the support (the same lo/hi
    # in every speed band here), the speed coordinate untouched
    np.testing.assert_allclose(seen[:, 0], np.clip(raw[:, 0], 0.45, 0.55), atol=1e-6)
    np.testing.assert_allclose(seen[:, 1], raw[:, 1], atol=1e-6)


@pytest.mark.parametrize("bad, msg", [
    ({"lo": [0.4], "hi": [0.6]}, "speed_centres"),
    ({"speed_centres": [0.5, 0.6], "lo": [0.4], "hi": [0.6]}, "one length"),
    ({"speed_centres": [0.5], "lo": [float("nan")], "hi": [0.6]}, "non-finite"),
    ({"speed_centres": [0.5], "lo": [0.7], "hi": [0.6]}, "lo <= hi"),
])
def test_a_malformed_gamma_support_is_rejected_when_the_controller_is_built(tiny_runtime, bad, msg):
    from gfnn.locomotion.controller import Controller, ControllerConfig

    rt, _ = tiny_runtime
    with pytest.raises(ValueError, match=msg):
        Controller(rt, config=ControllerConfig(clamp_gamma=True), gamma_support=bad)


def test_a_given_gamma_overrides_the_gamma_function_in_numpy_torch_and_crowd(tiny_runtime, small_data):
    import torch

    from gfnn.nn.crowd import CrowdRuntime

    rt, pred = tiny_runtime
    x = small_data.x_test[:5].astype(np.float32)
    own = rt.gamma_fn.numpy(x, None)
    other = np.tile(np.array([[0.05, 0.7]], np.float32), (5, 1))
    y_own, y_other = rt.predict(x, own), rt.predict(x, other)
    assert np.allclose(y_own, rt.predict(x), atol=1e-5) and not np.allclose(y_other, y_own, atol=1e-3)
    yt = pred.predict(torch.from_numpy(x), torch.from_numpy(other)).numpy()
    assert np.allclose(yt, y_other, atol=1e-4 * (1 + np.abs(y_other).max()))
    cr = CrowdRuntime(pred, dtype="float32")
    assert np.allclose(cr.predict(x, other), y_other, atol=1e-3 * (1 + np.abs(y_other).max()))


def test_example_history_reproduces_the_start_inputs_past_trajectory(tiny_runtime, small_data):
    from gfnn.locomotion.controller import Control, Controller
    from gfnn.locomotion.features import unpack_input

    rt, _ = tiny_runtime
    s = small_data.spec
    tp = small_data.x_train[:, :2 * (s.past + s.future)].reshape(len(small_data.x_train), -1, 2)
    j = int(np.argmax(np.linalg.norm(tp[:, 0], axis=1)))             # the fastest past of the take
    x0 = small_data.x_train[j].astype(np.float64)
    c = Controller(rt, initial_input=x0, root=(30.0, 0.0, -20.0), yaw=0.7)
    c.reset(root=(30.0, 0.0, -20.0), yaw=0.7, history="example")
    c.step(Control(c.yaw, 0.0))
    first = unpack_input(c.last_input, s)
    want = unpack_input(x0, s)
    assert np.abs(want["traj_pos"][: s.past]).max() > 10.0              # a real, moving past
    np.testing.assert_allclose(first["traj_pos"][: s.past], want["traj_pos"][: s.past], atol=1e-6)
    np.testing.assert_allclose(first["traj_dir"][: s.past], want["traj_dir"][: s.past], atol=1e-6)
    np.testing.assert_allclose(first["joint_pos"], want["joint_pos"], atol=1e-6)
    assert np.linalg.norm(c.v_target) > 0                            # the request starts at the example's velocity
    c.reset(history="standing")                                      # the protocol's start: a standing past
    c.step(Control(c.yaw, 0.0))
    assert np.abs(unpack_input(c.last_input, s)["traj_pos"][: s.past]).max() == 0.0
    with pytest.raises(ValueError, match="history"):
        c.reset(history="moving")


class _Scripted:
    """The tiny runtime with its root displacement replaced: straight ahead at ``speed`` cm/s."""

    def __init__(self, rt, spec):
        from gfnn.locomotion.features import output_layout

        self.rt, self.header, self.speed = rt, rt.header, 0.0
        self.cols, self.fps = output_layout(spec).slice("root_disp"), spec.fps

    def predict(self, x):
        y = np.array(self.rt.predict(x), dtype=np.float64)
        y[..., self.cols] = [0.0, self.speed / self.fps]
        return y


def test_start_assist_kicks_a_still_character_then_hands_back_the_request(tiny_runtime, small_data):
    rt, _ = tiny_runtime
    lenient = dict(diverge_bone_ratio=(0.0, 1e9), diverge_joint_radius=1e9, diverge_root_speed=1e9)
    model = _Scripted(rt, small_data.spec)
    c = Controller(model, config=ControllerConfig(start_assist=150.0, start_assist_s=0.5, **lenient))
    fed = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for _ in range(30):                       # a character that never starts: one kick, no surges
            c.step(Control(0.0, 40.0))
            fed.append(c.desired_speed)
    assert fed[:12] == [150.0] * 12 and fed[12:] == [40.0] * 18 and c.report.to_dict()["start_assists"] == 1

    c.reset()
    fed = []
    for k in range(40):                           # starts walking at 60 cm/s on the third frame
        model.speed = 60.0 if k >= 2 else 0.0
        fr = c.step(Control(0.0, 40.0))
        fed.append(c.desired_speed)
        assert fr.control.speed == 40.0           # the frames keep the user's request
    assert fed[:12] == [150.0] * 12 and fed[12:] == [40.0] * 28 and c.report.start_assists == 1

    c.reset()
    model.speed = 0.0
    for v, want in ((0.0, 0.0), (200.0, 200.0), (40.0, 150.0), (5.0, 5.0), (40.0, 150.0)):
        c.step(Control(0.0, v))                   # none when asked to stand or for more than the kick;
        assert c.desired_speed == want, (v, want)  # a stop cancels a kick and arms the next
    assert c.report.start_assists == 2

    header = {**rt.header, "meta": {**rt.header["meta"], "locomotion": {
        **rt.header["meta"]["locomotion"], "acceleration_limit_cm_s2": 240.0}}}
    model.header = header                         # with the acceleration limit: the kick passes it,
    lim = Controller(model, config=ControllerConfig(start_assist=150.0, limit_accel=True, **lenient))
    fed = []
    for _ in range(26):                           # then the limit brings the request down 10 a frame
        lim.step(Control(0.0, 40.0))
        fed.append(lim.desired_speed)
    np.testing.assert_allclose(fed, [150.0] * 12 + [140.0 - 10.0 * k for k in range(11)] + [40.0] * 3)

    class Broken(_Scripted):
        def predict(self, x):
            return np.full_like(super().predict(x), np.nan)

    held = Controller(Broken(rt, small_data.spec), config=ControllerConfig(start_assist=150.0, recover_after=5))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        held.step(Control(0.0, 40.0))            # the first frame kicks (nothing rejected yet) ...
        kicks = held.report.start_assists
        for _ in range(12):                       # ... none while frames are rejected, one after each re-init
            held.step(Control(0.0, 40.0))
    assert kicks == 1 and held.report.rejected == 13 and held.report.recoveries == 2
    assert held.report.start_assists == 1 + held.report.recoveries
    held = Controller(Broken(rt, small_data.spec), config=ControllerConfig(start_assist=150.0, recover_after=100))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        held.step(Control(0.0, 0.0))              # rejected while standing: the kick is armed ...
        for _ in range(5):
            held.step(Control(0.0, 40.0))        # ... but not given while the divergence is held
    assert held.report.rejected == 6 and held.report.start_assists == 0 and held.desired_speed == 40.0

    off = Controller(model, config=ControllerConfig(**lenient))
    for _ in range(3):
        off.step(Control(0.0, 40.0))
    assert off.desired_speed == 40.0 and off.report.start_assists == 0


@pytest.mark.parametrize("bad", [dict(start_assist=5.0), dict(start_assist=float("nan")),
                                 dict(start_assist_s=-1.0), dict(still_speed=float("inf")),
                                 dict(start_assist=500.0), dict(start_assist=150.0, start_assist_s=0.0)])
def test_a_bad_start_assist_is_refused(bad):
    with pytest.raises(ValueError, match="start_assist|still_speed"):
        ControllerConfig(**bad)


@pytest.fixture()
def locomotion_model_file(tmp_path):
    """An untrained 210 -> 351 model file with a minimal meta.locomotion (initial_input)."""
    from gfnn.io import save_model
    from gfnn.io.examples import example_predictor

    pred = example_predictor("mlp", in_features=210, out_features=351, hidden=(8,))
    return save_model(tmp_path / "m", pred, meta={"locomotion": {"initial_input": [0.0] * 210}})


@pytest.mark.parametrize("edit, match", [
    (lambda m: m.update(locomotion=[1]), "field 'meta.locomotion' must be an object"),
    (lambda m: m["locomotion"].update(spec=[1]), "field 'meta.locomotion.spec'"),
    (lambda m: m["locomotion"].update(spec={"past": 3}, initial_input=[0.0] * 198),
     "the model maps 210 -> 351 features, the features of meta.locomotion.spec are 198 -> 351"),
    (lambda m: m["locomotion"].update(skeleton={"parents": [-1, 0], "offsets": [[0, 0, 0]]}),
     r"field 'meta.locomotion.skeleton': parents \(2,\) and offsets \(1, 3\)"),
    (lambda m: m["locomotion"].update(turn_envelope=[1]), "field 'meta.locomotion.turn_envelope'"),
    (lambda m: m["locomotion"].update(turn_envelope={"speed_cm_s": [0, 100], "max_turn_rad_s": [1]}),
     "field 'meta.locomotion.turn_envelope'"),
    (lambda m: m["locomotion"].update(turn_envelope={"speed_cm_s": [100, 0], "max_turn_rad_s": [1, 1]}),
     "field 'meta.locomotion.turn_envelope': speed_cm_s must increase"),
    (lambda m: m["locomotion"].update(turn_envelope={"speed_cm_s": [0, 100], "max_turn_rad_s": [1, -1]}),
     "field 'meta.locomotion.turn_envelope': speed_cm_s must increase and max_turn_rad_s be >= 0"),
    (lambda m: m["locomotion"].update(acceleration_limit_cm_s2="fast"),
     "field 'meta.locomotion.acceleration_limit_cm_s2' must be a number >= 0, got 'fast'"),
    (lambda m: m["locomotion"].update(acceleration_limit_cm_s2=float("nan")),
     "field 'meta.locomotion.acceleration_limit_cm_s2'"),
    (lambda m: m["locomotion"].update(initial_input="abc"), r"initial_input \(meta.locomotion.initial_input\) must be"),
])
def test_load_controller_names_malformed_meta(locomotion_model_file, edit, match):
    """A model file whose meta.locomotion has the wrong types or sizes is a ValueError naming
    the file and the field on load, not a raw AttributeError/TypeError or a controller that
    fails (or reads garbage) frames later."""
    import json

    from gfnn.locomotion.controller import load_controller

    jpath = locomotion_model_file
    assert isinstance(load_controller(jpath), Controller)
    h = json.loads(jpath.read_text())
    edit(h["meta"])
    jpath.write_text(json.dumps(h))
    with pytest.raises(ValueError, match=rf"m\.json: {match}"):
        load_controller(jpath)


def test_a_gamma_that_reads_the_normalised_input_drives_the_controller(tiny_runtime):
    """A GFNN whose gamma is the sigmoid of normalised input columns (thesis §3.3): the
    controller computed gamma with no normalised input and crashed on every step."""
    import copy

    from gfnn.runtime.gamma import SigmoidGamma

    rt, _ = tiny_runtime
    rt2 = copy.copy(rt)
    rt2.gamma_fn = SigmoidGamma([0, 1])
    c = Controller(rt2)
    frames = c.rollout(Stick(0.0, 80.0), 5)
    assert len(frames) == 5 and not any("model_error" in k for k in c.report.reasons)
    g = np.asarray(frames[-1].gamma)
    x = np.asarray(c.last_input, np.float32)[None]
    np.testing.assert_allclose(g, 1.0 / (1.0 + np.exp(-rt.input_stats.apply(x)[0, :2])), rtol=1e-5)


@pytest.mark.parametrize("field,value", [("blend_pos", -1.0), ("control_tau_s", float("nan")), ("max_speed", 0.0),
                                         ("diverge_bone_ratio", (2.0, 3.0)), ("recover_after", -1),
                                         ("recover_after", 1.5), ("diverge_root_speed", True),
                                         ("diverge_turn_rate", 0.0), ("diverge_future_cm", float("nan")),
                                         ("start_assist_s", True), ("still_speed", "10")])
def test_controller_config_refuses_values_that_break_every_frame(field, value):
    """A negative blend exponent made the blend's last weight -inf and every input NaN for good;
    these fields were not checked."""
    with pytest.raises(ValueError, match=field):
        ControllerConfig(**{field: value})


def test_controller_config_number_fields():
    """Every float field but joint_blend (checked on its own) is in the one table of checked
    numbers; numpy scalars pass as the numbers they are."""
    import dataclasses

    from gfnn.locomotion.controller import _NUMBER_FIELDS

    floats = {f.name for f in dataclasses.fields(ControllerConfig) if f.type in ("float", float)}
    assert floats - {"joint_blend"} == set(_NUMBER_FIELDS)
    c = ControllerConfig(start_assist=np.float32(150.0), still_speed=np.int64(10), max_speed=np.float64(400.0))
    assert c.start_assist == 150.0
    assert ControllerConfig(diverge_turn_rate=float("inf")).diverge_turn_rate == math.inf
