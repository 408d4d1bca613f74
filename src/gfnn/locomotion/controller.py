"""Autoregressive locomotion controller on the numpy runtime (thesis §4.1, fig. 4-2).

Every frame (24 fps) the controller

1. reads the user's control - a requested direction (world yaw, 0 = +z, + = left) and
   speed (cm/s) - from a gamepad-like :class:`Stick`, a :class:`PathFollower`, a
   :class:`RandomStick` or any callable ``control(controller) -> Control``; non-finite
   values are ignored (the previous control is kept) and speeds are clamped to
   ``[0, max_speed]``, each with a :class:`ControlWarning` (once per kind) and a count;
2. smooths the requested velocity vector ``v_req`` into a target ``v_tgt`` (first-order,
   time constant ``control_tau_s``);
3. **blends the control into the network's predicted future trajectory** (the PFNN/MANN
   runtime scheme): with ``w_i = 1 - (1 - i / (TF - 1))^blend_pos`` for the future samples
   i = 1 .. TF-1, the displacement between consecutive samples becomes ``(1 - w_i) *
   predicted + w_i * v_tgt * TS / fps`` (so near samples keep the network's momentum and
   the last one follows the control), and the facing of sample i turns from the predicted
   one towards the requested direction by the fraction ``w_i`` (exponent ``blend_dir``);
4. builds the 210-vector of §4.2 (past trajectory from its own root history, the blended
   future, joint positions and velocities in the current character space) and evaluates
   the model (:class:`gfnn.runtime.RuntimeModel`: GFNN cubic, baked linear or constant,
   MANN, MLP);
5. moves the root by the predicted ``m`` and ``omega``; keeps the predicted future
   trajectory for the next frame's blend; sets the joint positions to
   ``joint_blend * predicted + (1 - joint_blend) * (previous + predicted velocity / fps)``
   (PFNN's 0.5 / 0.5 blend); rotations from the two-axis 6-D output (Gram-Schmidt).

Divergence: a frame whose output is non-finite, moves the root faster than
``diverge_root_speed``, puts a joint farther than ``diverge_joint_radius`` from the root or
whose *median* bone-length ratio (predicted / rest) leaves ``diverge_bone_ratio`` (the
skeleton collapsing or inflating; single-bone drift is a quality measure, not divergence)
is *rejected* (so is one that turns the root faster than ``diverge_turn_rate`` or predicts a
future sample farther than ``diverge_future_cm`` from the root, two bounds that are off by
default and in the evaluation protocol: without them finite garbage there is caught only
when it leads to a rejected frame later): the previous pose is emitted again (never a NaN pose), the event is counted
in :attr:`Controller.report` and, with ``on_divergence="raise"``, :class:`DivergenceError`
is raised instead. After ``recover_after`` consecutive rejected frames the pose and the
predicted trajectory are re-initialised from the start pose at the current root and yaw
(``report.recoveries``), so a live character does not freeze for good.

Optional turn limit (``limit_turn=True``; off in the evaluation protocol): the direction
used in step 3 turns towards the requested one at most at the rate the training data
shows at the current speed (``meta.locomotion.turn_envelope``: 95th percentile of the
turn rate per 25 cm/s speed band, written by training), so a live user's stick reversal
at a gallop becomes a wide turn the network has seen instead of a request outside the
data. Likewise ``limit_accel=True`` changes the requested speed at most at the data's
acceleration (``meta.locomotion.acceleration_limit_cm_s2``, 95th percentile).

Optional grid-coordinate clamp (``clamp_gamma=True``, GFNN only; off in the headline
setting): the controller computes the GFNN's gamma itself and clips the direction
coordinate into the training data's support at the current speed coordinate
(``meta.locomotion.gamma_support``, :func:`gfnn.locomotion.gamma.gamma_support`), so a
request far outside the data (a reversal at speed) uses the experts that saw data instead
of the grid corner's extrapolation.

Optional start assist (``start_assist`` > 0 cm/s; off in every evaluation setting): the
thesis's features carry no gait or intent input, and from a standstill a request of 40-100
cm/s leaves both GFNN and MANN standing (the results page's standstill start test), while
150 cm/s starts every model tried. So when the character is still (root slower than
``still_speed`` over the last 0.5 s) and asked for more than ``still_speed`` but less than
``start_assist``, the controller requests ``start_assist`` for ``start_assist_s`` seconds
(past the acceleration limit, if on, which then brings the request down to the user's),
then the user's speed. One kick per start: a reset, a request at or below ``still_speed``
(which cancels a kick) or a re-initialisation after a divergence arms the next; none while
a divergence is held. ``report.start_assists`` counts them; the frames keep the user's control.

Output: :meth:`Controller.stream` yields :class:`Frame` objects (a live pose stream);
:meth:`Controller.rollout` collects them and :func:`frames_to_motion` / :func:`save_rollout_bvh`
turn them into a :class:`gfnn.motion.Motion` / BVH file on the model's skeleton.
"""

from __future__ import annotations

import math
import numbers
import os
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gfnn.locomotion.features import (LocomotionSpec, char_to_world, input_layout, output_layout, pack_input,
                                      planar, unpack_input, unpack_output, unplanar, world_to_char, wrap_angle,
                                      yaw_quat)
from gfnn.locomotion.gamma import check_support, clamp_to_support
from gfnn.motion import quat as Q

__all__ = ["ControllerConfig", "Control", "Frame", "Controller", "Stick", "PathFollower", "RandomStick",
           "ControlWarning", "DivergenceError", "frames_to_motion", "save_rollout_bvh", "load_controller",
           "load_locomotion_runtime"]


class ControlWarning(UserWarning):
    """A control input was NaN/Inf or out of range and was ignored or clamped."""


class DivergenceError(RuntimeError):
    """The rollout diverged (``on_divergence="raise"``)."""


#: the number fields :class:`ControllerConfig` checks: name -> (0 allowed, inf allowed)
_NUMBER_FIELDS: dict[str, tuple[bool, bool]] = {
    "control_tau_s": (True, False), "blend_pos": (True, False), "blend_dir": (True, False),   # 0: no smoothing/blend
    "max_speed": (False, False), "max_abs_direction": (False, False), "diverge_root_speed": (False, False),
    "diverge_joint_radius": (False, False), "turn_margin": (False, False), "accel_margin": (False, False),
    "diverge_turn_rate": (False, True), "diverge_future_cm": (False, True),   # opt-in bounds: inf is off
    "start_assist": (True, False), "start_assist_s": (True, False), "still_speed": (True, False),
}


@dataclass(frozen=True)
class ControllerConfig:
    """Runtime settings (fixed in ``docs/results/locomotion_protocol.md`` §5)."""

    control_tau_s: float = 0.2
    blend_pos: float = 1.5
    blend_dir: float = 1.5
    joint_blend: float = 0.5
    max_speed: float = 400.0
    max_abs_direction: float = 1e6        # |direction| beyond this (rad) is treated as invalid
    diverge_root_speed: float = 1000.0    # cm/s
    diverge_joint_radius: float = 300.0   # cm from the root
    diverge_bone_ratio: tuple[float, float] = (0.5, 2.0)   # bounds of the median ratio
    diverge_turn_rate: float = math.inf   # rad/s of the predicted root turn (inf: off, the protocol's setting)
    diverge_future_cm: float = math.inf   # cm from the root to the farthest predicted future sample (inf: off)
    on_divergence: str = "hold"           # "hold" (emit the last good pose) or "raise"
    recover_after: int = 12               # consecutive rejections before a pose reset (0: never)
    limit_turn: bool = False              # turn the requested direction at most at the data's rate
    turn_margin: float = 1.0              # x the model file's turn envelope (meta.locomotion.turn_envelope)
    limit_accel: bool = False             # change the requested speed at most at the data's rate
    accel_margin: float = 1.0             # x meta.locomotion.acceleration_limit_cm_s2
    clamp_gamma: bool = False             # GFNN: clip gamma_1 into the data's support (meta.locomotion.gamma_support)
    start_assist: float = 0.0             # cm/s requested for start_assist_s when a still character is asked to move (0: off)
    start_assist_s: float = 0.5
    still_speed: float = 10.0             # cm/s: root speed over the last 0.5 s below this counts as still

    def __post_init__(self):
        if self.on_divergence not in ("hold", "raise"):
            raise ValueError(f"on_divergence must be 'hold' or 'raise', got {self.on_divergence!r}")
        if not 0.0 <= self.joint_blend <= 1.0:
            raise ValueError(f"joint_blend must be in [0, 1], got {self.joint_blend}")
        # a negative blend exponent makes the last weight -inf and every input NaN, for good
        for f, (zero_ok, inf_ok) in _NUMBER_FIELDS.items():
            v = getattr(self, f)
            ok = (isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_)) and not math.isnan(v)
                  and (v >= 0.0 if zero_ok else v > 0.0) and (inf_ok or math.isfinite(v)))
            if not ok:
                raise ValueError(f"{f} must be a {'' if inf_ok else 'finite '}number {'>= 0' if zero_ok else '> 0'}"
                                 f"{' (inf: off)' if inf_ok else ''}, got {v!r}")
        lo, hi = (tuple(self.diverge_bone_ratio) + (None, None))[:2]
        if not (isinstance(lo, (int, float)) and isinstance(hi, (int, float)) and 0.0 <= lo < 1.0 < hi
                and math.isfinite(hi)) or len(tuple(self.diverge_bone_ratio)) != 2:
            raise ValueError(f"diverge_bone_ratio must be (low, high) with 0 <= low < 1 < high, got "
                             f"{self.diverge_bone_ratio!r}")
        if isinstance(self.recover_after, bool) or not isinstance(self.recover_after, int) or self.recover_after < 0:
            raise ValueError(f"recover_after must be a whole number >= 0 (0: never), got {self.recover_after!r}")
        if self.start_assist:
            if not self.still_speed < self.start_assist <= self.max_speed:
                raise ValueError(f"start_assist ({self.start_assist:g} cm/s) must be 0 (off) or exceed the still "
                                 f"speed (still_speed, {self.still_speed:g} cm/s) and be at most max_speed "
                                 f"({self.max_speed:g} cm/s)")
            if self.still_speed <= 0.0 or self.start_assist_s <= 0.0:
                raise ValueError("start_assist needs still_speed > 0 and start_assist_s > 0")


@dataclass
class Control:
    """Requested world direction (rad, 0 = +z, + = towards +x) and speed (cm/s)."""

    direction: float
    speed: float


@dataclass
class Frame:
    """One emitted pose (world space, cm)."""

    index: int
    root: np.ndarray                # (3,) on the ground
    yaw: float
    joint_positions: np.ndarray     # (J, 3)
    joint_rotations: np.ndarray     # (J, 4) global xyzw
    control: Control
    gamma: np.ndarray | None        # (2,) for a GFNN
    diverged: bool                  # this frame was rejected and the last good pose repeated


@dataclass
class RolloutReport:
    frames: int = 0
    rejected: int = 0
    first_divergence: int | None = None
    reasons: dict = field(default_factory=dict)
    control_ignored: int = 0
    control_clamped: int = 0
    recoveries: int = 0
    start_assists: int = 0

    @property
    def diverged(self) -> bool:
        return self.rejected > 0

    def to_dict(self) -> dict:
        return {"frames": self.frames, "rejected": self.rejected, "diverged": self.diverged,
                "first_divergence": self.first_divergence, "reasons": dict(self.reasons),
                "control_ignored": self.control_ignored, "control_clamped": self.control_clamped,
                "recoveries": self.recoveries, "start_assists": self.start_assists}


# ---------------------------------------------------------------------------------------
# control sources
# ---------------------------------------------------------------------------------------
class Stick:
    """A constant gamepad stick; change ``direction``/``speed`` between frames."""

    def __init__(self, direction: float = 0.0, speed: float = 0.0):
        self.direction, self.speed = direction, speed

    def __call__(self, controller) -> Control:
        return Control(self.direction, self.speed)


class RandomStick:
    """Random control for free rollouts: every U(``hold_s``) seconds a new direction
    (uniform in [-pi, pi) relative to the current facing) and speed (uniform in [0,
    ``max_speed``], a stop with probability ``p_stop``)."""

    def __init__(self, seed: int = 0, hold_s: tuple[float, float] = (1.0, 4.0), max_speed: float = 300.0,
                 p_stop: float = 0.1, fps: float = 24.0):
        self.rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x571C]))
        self.hold_s, self.max_speed, self.p_stop, self.fps = hold_s, max_speed, p_stop, fps
        self._left = 0
        self._ctrl = Control(0.0, 0.0)

    def __call__(self, controller) -> Control:
        if self._left <= 0:
            rel = self.rng.uniform(-np.pi, np.pi)
            sp = 0.0 if self.rng.random() < self.p_stop else self.rng.uniform(0.0, self.max_speed)
            self._ctrl = Control(float(wrap_angle(controller.yaw + rel)), float(sp))
            self._left = int(round(self.rng.uniform(*self.hold_s) * self.fps))
        self._left -= 1
        return self._ctrl


class PathFollower:
    """Follow a :class:`gfnn.locomotion.path.ClosedPath` at a :class:`SpeedProfile`.

    Progress is the arc length of the nearest path point within ``[-behind, +ahead]`` cm of
    the previous progress (unwrapped: 1 lap = ``path.length``); the requested direction
    points at the path point ``lookahead_cm + lookahead_s * speed`` ahead; the requested
    speed is the profile at the current progress. Per-frame records in ``history``.
    """

    def __init__(self, path, profile, lookahead_cm: float = 100.0, lookahead_s: float = 0.5,
                 behind: float = 100.0, ahead: float = 400.0):
        self.path, self.profile = path, profile
        self.lookahead_cm, self.lookahead_s = lookahead_cm, lookahead_s
        self.behind, self.ahead = behind, ahead
        self.progress = 0.0
        self.history: dict[str, list[float]] = {"progress": [], "distance": [], "requested": []}

    @property
    def laps(self) -> float:
        return self.progress / self.path.length

    def __call__(self, controller) -> Control:
        p = np.array([controller.root[0], controller.root[2]])
        s, d = self.path.nearest(p, self.progress, self.behind, self.ahead)
        self.progress = s
        v = float(self.profile(s / self.path.length))
        q = self.path.point_at(s + self.lookahead_cm + self.lookahead_s * v)
        direction = math.atan2(q[0] - p[0], q[1] - p[1])
        self.history["progress"].append(s)
        self.history["distance"].append(d)
        self.history["requested"].append(v)
        return Control(direction, v)


# ---------------------------------------------------------------------------------------
# the controller
# ---------------------------------------------------------------------------------------
def _blend_weights(n: int, exponent: float) -> np.ndarray:
    i = np.arange(n) / max(n - 1, 1)
    return 1.0 - (1.0 - i) ** float(exponent)


class Controller:
    """Autoregressive controller (module docstring).

    ``model``: a :class:`gfnn.runtime.RuntimeModel` (or anything with ``predict(x) -> y``
    and, optionally, ``gamma_fn``); ``spec``: the feature spec; ``initial_input``: a raw
    210-vector to start from (default: the model file's ``meta.locomotion.initial_input``):
    its joint positions, velocities and *future* trajectory are used, while the past
    trajectory starts as a standing history at ``root`` and the smoothed request at 0;
    ``skeleton``: dict ``{names, parents, offsets}`` (for bone checks and BVH).
    """

    def __init__(self, model, spec: LocomotionSpec | None = None, initial_input=None, skeleton: dict | None = None,
                 config: ControllerConfig | None = None, root=(0.0, 0.0, 0.0), yaw: float = 0.0,
                 gamma_support: dict | None = None):
        meta = ((getattr(model, "header", None) or {}).get("meta") or {}).get("locomotion", {})
        if spec is None:
            spec = LocomotionSpec.from_dict(meta["spec"]) if "spec" in meta else LocomotionSpec()
        self.spec = spec
        self.model = model
        self.config = config or ControllerConfig()
        self.skeleton = skeleton if skeleton is not None else meta.get("skeleton")
        if initial_input is None:
            if "initial_input" not in meta:
                raise ValueError("no initial_input given and the model file has none (meta.locomotion)")
            initial_input = meta["initial_input"]
        try:
            x0 = np.asarray(initial_input, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"initial_input (meta.locomotion.initial_input) must be {input_layout(spec).size} "
                             f"numbers, got {str(initial_input)[:40]!r}") from None
        if x0.shape != (input_layout(spec).size,):
            raise ValueError(f"initial_input has shape {x0.shape}, expected ({input_layout(spec).size},)")
        if not np.isfinite(x0).all():
            raise ValueError("initial_input is not finite")
        self._x0 = x0
        if self.skeleton is not None:
            par = np.asarray(self.skeleton["parents"], dtype=np.int64)
            off = np.asarray(self.skeleton["offsets"], dtype=np.float64)
            self._bone_child = np.flatnonzero((par >= 0) & (np.linalg.norm(off, axis=1) > 1e-3))
            self._bone_parent = par[self._bone_child]
            self._bone_rest = np.linalg.norm(off[self._bone_child], axis=1)
        else:
            self._bone_child = None
        env = meta.get("turn_envelope")
        self._envelope = None
        if env:
            self._envelope = (np.asarray(env["speed_cm_s"], dtype=np.float64),
                              np.asarray(env["max_turn_rad_s"], dtype=np.float64))
        if self.config.limit_turn and self._envelope is None:
            raise ValueError("limit_turn needs meta.locomotion.turn_envelope in the model file")
        self._accel = meta.get("acceleration_limit_cm_s2")
        if self.config.limit_accel and not self._accel:
            raise ValueError("limit_accel needs meta.locomotion.acceleration_limit_cm_s2 in the model file")
        self._support = gamma_support if gamma_support is not None else meta.get("gamma_support")
        if self.config.clamp_gamma:
            gfn = getattr(model, "gamma_fn", None)
            if gfn is None or getattr(gfn, "external", False):
                raise ValueError("clamp_gamma needs a GFNN whose gamma function is computed from the input")
            if not self._support:
                raise ValueError("clamp_gamma needs meta.locomotion.gamma_support in the model file "
                                 "or a gamma_support argument (gfnn.locomotion.gamma.gamma_support)")
            self._support = check_support(self._support)
        self._wpos = _blend_weights(spec.future, self.config.blend_pos)
        self._wdir = _blend_weights(spec.future, self.config.blend_dir)
        self.reset(root, yaw)

    # -- state ---------------------------------------------------------------------
    def reset(self, root=(0.0, 0.0, 0.0), yaw: float = 0.0, history: str = "standing") -> None:
        """Start again at ``root``/``yaw`` from the start input. ``history="standing"`` (the
        evaluation protocol's): the past trajectory is a standing history and the smoothed
        request starts at 0. ``"example"``: the past trajectory is the start input's own (its
        samples, linear in between) and the smoothed request starts at its velocity, so a
        character can be spawned mid-stride and its first input equals the start input."""
        if history not in ("standing", "example"):
            raise ValueError(f"history must be 'standing' or 'example', got {history!r}")
        s = self.spec
        self.root = np.array(root, dtype=np.float64)
        self.root[1] = 0.0
        self.yaw = float(yaw)
        self.index = 0
        H = s.past_frames + 1
        self._hist_root = np.repeat(self.root[None], H, axis=0)
        self._hist_yaw = np.full(H, self.yaw)
        self._init_pose()
        self.v_target = np.zeros(3)
        self._rejected_run = 0
        self._control = Control(self.yaw, 0.0)
        self.desired_direction = self.yaw
        self.desired_speed = 0.0
        self._assist_left = 0
        self._assist_armed = True
        self.last_gamma: np.ndarray | None = None
        self.last_input: np.ndarray | None = None
        self.report = RolloutReport()
        self._warned: set[str] = set()
        if history == "example":
            parts = unpack_input(self._x0, s)
            frames = np.append(np.arange(-s.past, 0) * s.step, 0).astype(np.float64)   # sample frames, then t
            pts = np.vstack([parts["traj_pos"][: s.past], [[0.0, 0.0]]])
            d = parts["traj_dir"][: s.past]
            ang = np.append(np.unwrap(np.arctan2(d[:, 1], d[:, 0])), 0.0)
            t = np.arange(-s.past_frames, 1, dtype=np.float64)
            planar_hist = np.stack([np.interp(t, frames, pts[:, 0]), np.interp(t, frames, pts[:, 1])], -1)
            self._hist_root = self.root + char_to_world(unplanar(planar_hist), self.yaw)
            self._hist_yaw = self.yaw + np.interp(t, frames, ang)
            f1 = parts["traj_pos"][s.past + 1] if s.future > 1 else np.zeros(2)
            self.v_target = char_to_world(unplanar(f1), self.yaw) / (s.step * s.dt)
            self.desired_speed = float(np.linalg.norm(self.v_target))
            if self.desired_speed > 0:
                self.desired_direction = float(math.atan2(self.v_target[0], self.v_target[2]))

    def _init_pose(self) -> None:
        """Pose, velocities and predicted future from the start input, at the current root."""
        s = self.spec
        parts = unpack_input(self._x0, s)
        fut_p = parts["traj_pos"][s.past:]
        fut_d = parts["traj_dir"][s.past:]
        self._fut_root = self.root + char_to_world(unplanar(fut_p), self.yaw)
        self._fut_yaw = self.yaw + np.arctan2(fut_d[:, 1], fut_d[:, 0])
        self.joint_pos = self.root + char_to_world(parts["joint_pos"], self.yaw)
        self.joint_vel = char_to_world(parts["joint_vel"], self.yaw)
        self.joint_rot = np.tile(yaw_quat(self.yaw), (s.num_joints, 1))

    def _warn(self, kind: str, msg: str) -> None:
        if kind not in self._warned:
            self._warned.add(kind)
            warnings.warn(msg, ControlWarning, stacklevel=3)

    def sanitize(self, control: Control | None) -> Control:
        """Ignore non-finite control values (keep the previous), clamp the speed."""
        prev = self._control
        if control is None:
            return prev
        d, v = control.direction, control.speed
        try:
            d, v = float(d), float(v)
        except (TypeError, ValueError):
            self.report.control_ignored += 1
            self._warn("type", f"control {control!r} is not numeric: ignored")
            return prev
        if not math.isfinite(d) or abs(d) > self.config.max_abs_direction:
            self.report.control_ignored += 1
            self._warn("direction", f"control direction {d!r} is invalid: previous direction kept")
            d = prev.direction
        if not math.isfinite(v):
            self.report.control_ignored += 1
            self._warn("speed", f"control speed {v!r} is not finite: previous speed kept")
            v = prev.speed
        vc = min(max(v, 0.0), self.config.max_speed)
        if vc != v:
            self.report.control_clamped += 1
            self._warn("clamp", f"control speed {v!r} clamped to [0, {self.config.max_speed}] cm/s")
        return Control(float(wrap_angle(d)), vc)

    # -- one frame -------------------------------------------------------------------
    def max_turn_rate(self, speed: float) -> float:
        """Largest turn rate (rad/s) of the training data at ``speed`` (cm/s), x margin."""
        sp, w = self._envelope
        return float(np.interp(speed, sp, w)) * self.config.turn_margin

    def is_still(self) -> bool:
        """Whether the root moved slower than ``still_speed`` over the last 0.5 s."""
        k = min(max(1, int(round(0.5 * self.spec.fps))), len(self._hist_root) - 1)
        d = self._hist_root[-1] - self._hist_root[-1 - k]
        return math.hypot(float(d[0]), float(d[2])) * self.spec.fps / k < self.config.still_speed

    def _start_kick(self, speed: float) -> float | None:
        """The start assist (``start_assist`` > 0): the speed to request this frame instead of
        the user's, or None. A still character asked for more than ``still_speed`` but less than
        ``start_assist`` gets ``start_assist`` for ``start_assist_s`` seconds. One kick per
        start: it is armed again by a reset, a request at or below ``still_speed`` (which also
        cancels a kick) and a pose re-initialisation after a divergence; none is given while a
        divergence is being held (the root stands still there because frames are rejected)."""
        cfg = self.config
        if cfg.start_assist <= 0.0:
            return None
        if speed <= cfg.still_speed:
            self._assist_left, self._assist_armed = 0, True
            return None
        if (self._assist_armed and self._assist_left == 0 and speed < cfg.start_assist and self._rejected_run == 0
                and self.is_still()):
            self._assist_left = max(1, int(round(cfg.start_assist_s * self.spec.fps)))
            self._assist_armed = False
            self.report.start_assists += 1
        if self._assist_left > 0:
            self._assist_left -= 1
            return max(speed, cfg.start_assist)
        return None

    def _blend_future(self, ctrl: Control) -> tuple[np.ndarray, np.ndarray]:
        s, cfg = self.spec, self.config
        dt = s.dt
        if cfg.limit_turn:
            d = float(wrap_angle(ctrl.direction - self.desired_direction))
            lim = self.max_turn_rate(float(np.linalg.norm(self.v_target))) * dt
            self.desired_direction = float(wrap_angle(self.desired_direction + max(-lim, min(lim, d))))
        else:
            self.desired_direction = ctrl.direction
        direction = self.desired_direction
        kick = self._start_kick(ctrl.speed)
        if cfg.limit_accel:
            dv = ctrl.speed - self.desired_speed
            lim = float(self._accel) * cfg.accel_margin * dt
            self.desired_speed += max(-lim, min(lim, dv))
        else:
            self.desired_speed = ctrl.speed
        if kick is not None:   # past the acceleration limit: a ramp to the kick would be no kick
            self.desired_speed = kick
        a = 1.0 - math.exp(-dt / cfg.control_tau_s) if cfg.control_tau_s > 0 else 1.0
        v_req = self.desired_speed * np.array([math.sin(direction), 0.0, math.cos(direction)])
        self.v_target = self.v_target + a * (v_req - self.v_target)
        step = self.v_target * (s.step * dt)
        pred = self._fut_root - self._fut_root[0] + self.root  # re-anchor at the current root
        disp = np.diff(pred, axis=0)
        w = self._wpos[1:, None]
        disp = (1.0 - w) * disp + w * step[None]
        fut = np.concatenate([self.root[None], self.root + np.cumsum(disp, axis=0)])
        dy = wrap_angle(direction - self._fut_yaw)
        fyaw = self._fut_yaw + self._wdir * dy
        fyaw[0] = self.yaw
        return fut, fyaw

    def _input(self, fut_root, fut_yaw) -> np.ndarray:
        s = self.spec
        idx = np.arange(-s.past, 0) * s.step + s.past_frames  # positions in the history ring
        past_root = self._hist_root[idx]
        past_yaw = self._hist_yaw[idx]
        roots = np.concatenate([past_root, fut_root])
        yaws = np.concatenate([past_yaw, fut_yaw])
        tp = planar(world_to_char(roots - self.root, self.yaw))
        dpsi = yaws - self.yaw
        td = np.stack([np.cos(dpsi), np.sin(dpsi)], axis=-1)
        jp = world_to_char(self.joint_pos - self.root, self.yaw)
        jv = world_to_char(self.joint_vel, self.yaw)
        return pack_input(tp, td, jp, jv)

    def _check(self, root_new, pos, rot, turn: float = 0.0, future=None) -> str | None:
        cfg = self.config
        if not (np.isfinite(root_new).all() and np.isfinite(pos).all() and np.isfinite(rot).all()):
            return "non_finite"
        if math.isfinite(cfg.diverge_turn_rate) and abs(turn) * self.spec.fps > cfg.diverge_turn_rate:
            return "turn_rate"
        if (math.isfinite(cfg.diverge_future_cm) and future is not None and len(future)
                and np.linalg.norm(future, axis=-1).max() > cfg.diverge_future_cm):
            return "future"
        if np.linalg.norm(root_new - self.root) * self.spec.fps > cfg.diverge_root_speed:
            return "root_speed"
        if np.linalg.norm(pos - root_new, axis=1).max() > cfg.diverge_joint_radius:
            return "joint_radius"
        if self._bone_child is not None and len(self._bone_child):
            L = np.linalg.norm(pos[self._bone_child] - pos[self._bone_parent], axis=1) / self._bone_rest
            lo, hi = cfg.diverge_bone_ratio
            med = float(np.median(L))
            if not lo <= med <= hi:
                return "bone_length"
        return None

    def step(self, control: Control | Callable | None = None) -> Frame:
        """Advance one frame; ``control`` is a :class:`Control` or a control source."""
        if callable(control) and not isinstance(control, Control):
            control = control(self)
        ctrl = self.sanitize(control)
        self._control = ctrl
        s, cfg = self.spec, self.config
        fut_root, fut_yaw = self._blend_future(ctrl)
        x = self._input(fut_root, fut_yaw)
        self.last_input = x
        reason = None
        gamma = None
        try:
            gfn = getattr(self.model, "gamma_fn", None)
            if gfn is not None and not getattr(gfn, "external", False):
                x32 = x[None].astype(np.float32)
                stats = getattr(self.model, "input_stats", None)   # a gamma may read the normalised input
                with np.errstate(all="ignore"):
                    xn = stats.apply(x32) if stats is not None else None
                g = gfn.numpy(x32, xn)
                if cfg.clamp_gamma:
                    g = clamp_to_support(g, self._support)
                gamma = np.asarray(g[0], dtype=np.float64)
            with np.errstate(all="ignore"):
                if cfg.clamp_gamma:
                    y = np.asarray(self.model.predict(x.astype(np.float32), gamma.astype(np.float32)), dtype=np.float64)
                else:
                    y = np.asarray(self.model.predict(x.astype(np.float32)), dtype=np.float64)
        except (ValueError, FloatingPointError) as exc:  # non-finite input/gamma rejected by the runtime
            y = None
            reason = f"model_error: {exc}"
        if y is not None and not np.isfinite(y).all():
            reason = "non_finite"
        if reason is None:
            out = unpack_output(y, s)
            m = unplanar(out["root_disp"])
            root_new = self.root + char_to_world(m, self.yaw)
            root_new[1] = 0.0
            yaw_new = self.yaw + float(out["root_turn"])
            jp = root_new + char_to_world(out["joint_pos"], yaw_new)
            jv = char_to_world(out["joint_vel"], yaw_new)
            pos = cfg.joint_blend * jp + (1.0 - cfg.joint_blend) * (self.joint_pos + jv * s.dt)
            with np.errstate(all="ignore"):
                qc = Q.q_from_6d(out["joint_rot"])
            rot = Q.qmul(yaw_quat(yaw_new)[None], qc)
            reason = self._check(root_new, pos, rot, float(out["root_turn"]), out["traj_pos"])
        diverged = reason is not None
        if diverged:
            self.report.rejected += 1
            key = reason.split(":")[0]
            self.report.reasons[key] = self.report.reasons.get(key, 0) + 1
            first = self.report.first_divergence is None
            if first:
                self.report.first_divergence = self.index
            if cfg.on_divergence == "raise":   # the error is the report: no warning that says "holding"
                raise DivergenceError(f"rollout diverged at frame {self.index}: {reason}")
            if first:
                warnings.warn(f"locomotion rollout diverged at frame {self.index} ({reason}); "
                              "holding the last good pose", RuntimeWarning, stacklevel=2)
            # hold: keep the state, stop the character (no NaN ever leaves the controller)
            self.joint_vel = np.zeros_like(self.joint_vel)
            self._rejected_run += 1
            if cfg.recover_after and self._rejected_run >= cfg.recover_after:
                self._init_pose()
                self.v_target = np.zeros(3)
                self._rejected_run = 0
                self._assist_left, self._assist_armed = 0, True   # a fresh start for the fresh pose
                self.report.recoveries += 1
        else:
            self._rejected_run = 0
            self.root, self.yaw = root_new, yaw_new
            self.joint_pos, self.joint_vel, self.joint_rot = pos, jv, rot
            self._fut_root = root_new + char_to_world(unplanar(out["traj_pos"]), yaw_new)
            d = out["traj_dir"]
            self._fut_yaw = yaw_new + np.arctan2(d[:, 1], d[:, 0])
            self.last_gamma = gamma
        self._hist_root = np.concatenate([self._hist_root[1:], self.root[None]])
        self._hist_yaw = np.concatenate([self._hist_yaw[1:], [self.yaw]])
        self.index += 1
        self.report.frames += 1
        return Frame(self.index, self.root.copy(), self.yaw, self.joint_pos.copy(), self.joint_rot.copy(),
                     ctrl, None if gamma is None else gamma.copy(), diverged)

    def trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """World roots (cm) of the trajectory the next input is built from: the ``past`` samples
        and the current root, (TP + 1, 3), and the network's last predicted future samples
        (TF, 3; the first is the current root's), before the next request is blended in."""
        s = self.spec
        idx = np.arange(-s.past, 0) * s.step + s.past_frames
        past = np.concatenate([self._hist_root[idx], self.root[None]])
        return past, self._fut_root - self._fut_root[0] + self.root

    def stream(self, control, frames: int | None = None) -> Iterator[Frame]:
        """Live pose stream: yields one :class:`Frame` per step, forever if ``frames`` is None."""
        n = 0
        while frames is None or n < frames:
            yield self.step(control)
            n += 1

    def rollout(self, control, frames: int, stop: Callable[[Controller], bool] | None = None) -> list[Frame]:
        """Run ``frames`` steps (or until ``stop(controller)``) and return the frames."""
        out = []
        for fr in self.stream(control, frames):
            out.append(fr)
            if stop is not None and stop(self):
                break
        return out


def load_controller(path: str | os.PathLike, config: ControllerConfig | None = None, root=(0.0, 0.0, 0.0),
                    yaw: float = 0.0, blas_threads: int | None = None) -> Controller:
    """A :class:`Controller` on the numpy runtime of a saved locomotion model file.
    ``blas_threads``: passed to :func:`gfnn.runtime.load_runtime` (process-wide; 1 is fastest
    for one frame at a time, see docs/model_files.md). What the file's ``meta.locomotion``
    lacks or gets wrong raises ``ValueError`` naming the file."""
    rt = load_locomotion_runtime(path, blas_threads=blas_threads)
    try:
        return Controller(rt, config=config, root=root, yaw=yaw)
    except KeyError as exc:     # a field the file's meta.locomotion lacks
        raise ValueError(f"{path}: field {exc.args[0]!r} missing in meta.locomotion") from None
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


def load_locomotion_runtime(path: str | os.PathLike, blas_threads: int | None = None):
    """The numpy runtime of a locomotion model file, its ``meta.locomotion`` checked (or, without
    one, its sizes against the dog's features): ``ValueError`` naming the file otherwise."""
    from gfnn.runtime import load_runtime

    rt = load_runtime(path, blas_threads=blas_threads)
    try:
        _check_locomotion_meta(rt)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    return rt


def _check_locomotion_meta(rt) -> None:
    """The types and sizes :func:`load_controller` needs in a model file's ``meta.locomotion``
    (what is missing, the :class:`Controller` names); ValueError naming the field."""
    meta = (rt.header.get("meta") or {}).get("locomotion")
    if meta is None:
        n_in, n_out = input_layout().size, output_layout().size
        if (rt.in_features, rt.out_features) != (n_in, n_out):
            raise ValueError(f"not a locomotion model: it maps {rt.in_features} -> {rt.out_features} features and has "
                             f"no meta.locomotion (a dog controller maps {n_in} -> {n_out}; train one with "
                             "`gfnn locomotion train`)")
        return
    if not isinstance(meta, dict):
        raise ValueError(f"field 'meta.locomotion' must be an object, got {type(meta).__name__}")
    try:
        spec = LocomotionSpec.from_dict(meta["spec"]) if "spec" in meta else LocomotionSpec()
    except (TypeError, ValueError) as exc:
        raise ValueError(f"field 'meta.locomotion.spec': {exc}") from None
    n_in, n_out = input_layout(spec).size, output_layout(spec).size
    if (rt.in_features, rt.out_features) != (n_in, n_out):
        raise ValueError(f"the model maps {rt.in_features} -> {rt.out_features} features, the features of "
                         f"meta.locomotion.spec are {n_in} -> {n_out}")
    sk = meta.get("skeleton")
    if sk is not None:
        J = spec.num_joints
        try:
            par = np.asarray(sk["parents"], dtype=np.int64)
            off = np.asarray(sk["offsets"], dtype=np.float64)
        except (TypeError, KeyError, ValueError) as exc:
            raise ValueError(f"field 'meta.locomotion.skeleton' needs numeric 'parents' and 'offsets' "
                             f"({exc})") from None
        if par.shape != (J,) or off.shape != (J, 3) or not np.isfinite(off).all():
            raise ValueError(f"field 'meta.locomotion.skeleton': parents {par.shape} and offsets {off.shape}, "
                             f"expected ({J},) and finite ({J}, 3) for the spec's {J} joints")
        if par[0] != -1 or ((par[1:] < 0) | (par[1:] >= np.arange(1, J))).any():
            raise ValueError(f"field 'meta.locomotion.skeleton.parents': each joint's parent must come before it "
                             f"(the root's is -1), got {par.tolist()}")
    env = meta.get("turn_envelope")
    if env:
        try:
            sp, w = (np.asarray(env[k], dtype=np.float64) for k in ("speed_cm_s", "max_turn_rad_s"))
        except (TypeError, KeyError, ValueError) as exc:
            raise ValueError(f"field 'meta.locomotion.turn_envelope' needs numeric 'speed_cm_s' and "
                             f"'max_turn_rad_s' ({exc})") from None
        if sp.ndim != 1 or sp.shape != w.shape or not len(sp) or not (np.isfinite(sp).all() and np.isfinite(w).all()):
            raise ValueError(f"field 'meta.locomotion.turn_envelope': speed_cm_s {sp.shape} and max_turn_rad_s "
                             f"{w.shape} must be finite lists of one length")
        if (np.diff(sp) <= 0).any() or (w < 0).any():
            raise ValueError("field 'meta.locomotion.turn_envelope': speed_cm_s must increase and max_turn_rad_s "
                             "be >= 0")
    acc = meta.get("acceleration_limit_cm_s2")
    if acc is not None and (isinstance(acc, bool) or not isinstance(acc, (int, float)) or not math.isfinite(acc)
                            or acc < 0):
        raise ValueError(f"field 'meta.locomotion.acceleration_limit_cm_s2' must be a number >= 0, got "
                         f"{str(acc)[:40]!r}")


# ---------------------------------------------------------------------------------------
# output
# ---------------------------------------------------------------------------------------
def frames_to_motion(frames: list[Frame], skeleton: dict, fps: float = 24.0, positions: str = "rotations",
                     name: str = "locomotion_rollout"):
    """A :class:`gfnn.motion.Motion` of the rollout on ``skeleton``.

    ``positions="rotations"``: local translations are the skeleton's rest offsets (bone
    lengths exact; joint positions follow from the predicted rotations and the root);
    ``"predicted"``: local translations from the predicted joint positions (every
    predicted position reproduced; bones may stretch).
    """
    from gfnn.motion.skeleton import Motion, Skeleton

    if not frames:
        raise ValueError("no frames")
    sk = Skeleton(list(skeleton["names"]), np.asarray(skeleton["parents"], dtype=np.int64),
                  np.asarray(skeleton["offsets"], dtype=np.float64))
    P = np.stack([f.joint_positions for f in frames])
    R = np.stack([f.joint_rotations for f in frames])
    m = Motion.from_global(sk, fps, P, R, name=name)
    if positions == "rotations":
        pos = np.broadcast_to(sk.offsets, m.positions.shape).copy()
        pos[:, 0] = P[:, 0]
        m = Motion(sk, fps, m.rotations, pos, name)
    elif positions != "predicted":
        raise ValueError(f"positions must be 'rotations' or 'predicted', got {positions!r}")
    return m


def save_rollout_bvh(frames: list[Frame], skeleton: dict, path: str | os.PathLike, fps: float = 24.0,
                     positions: str = "rotations") -> Path:
    """Write the rollout as a BVH file (cm, y up)."""
    from gfnn.motion.bvh import save_bvh

    return save_bvh(frames_to_motion(frames, skeleton, fps, positions), path)
