"""Locomotion features: the 210-input / 351-output layout of thesis §4.2 (lines 2022-2126).

Everything about the feature vectors is declared once, by :class:`LocomotionSpec`
(``TP = TF = 6`` trajectory samples in the past and future, ``TS = 4`` frames apart, at
24 fps, ``J = 27`` joints). The two :class:`~gfnn.data.layout.FeatureLayout` objects are
derived from it, so offsets are never written by hand:

Input ``x_t`` (``D_in = 4 (TP + TF) + 6 J = 210``)

===============  ============  ===========================================================
block            size          meaning (frame of reference: the character at frame t)
===============  ============  ===========================================================
``traj_pos``     2 (TP + TF)   ``r^t_i``, i = -TP .. TF-1: planar root location at frame
                               ``t + i TS`` (cm), point-major, each ``(forward, left)``
``traj_dir``     2 (TP + TF)   ``d^t_i``: facing at ``t + i TS`` as a unit vector
                               ``(cos dpsi, sin dpsi)``, ``dpsi`` = yaw change since t
``joint_pos``    3 J           ``j^t_k``: joint k's position (cm), character space
``joint_vel``    3 J           ``v^t_k``: joint k's world velocity (cm/s, backward
                               difference ``(g_t - g_{t-1}) fps``) rotated into character
                               space
===============  ============  ===========================================================

Output ``y_t`` (``D_out = 3 + 4 TF + 12 J = 351``), everything about frame t+1:

===============  ============  ===========================================================
``root_disp``    2             ``m^{t+1}``: root displacement t -> t+1 (cm) in the frame
                               of t, ``(forward, left)``
``root_turn``    1             ``omega^{t+1}``: yaw change t -> t+1 (rad, + = left)
``traj_pos``     2 TF          ``r^{t+1}_i``, i = 1 .. TF: root at ``t + 1 + (i-1) TS``
                               relative to frame t+1 (``r^{t+1}_1 = 0`` is constant)
``traj_dir``     2 TF          ``d^{t+1}_i`` likewise (``d^{t+1}_1 = (1, 0)`` constant)
``joint_pos``    3 J           ``j^{t+1}_k`` in the character space of t+1 (cm)
``joint_vel``    3 J           ``v^{t+1}_k`` (cm/s) in the character space of t+1
``joint_rot``    6 J           ``q^{t+1}_k``: global rotation of joint k relative to the
                               character frame, two-axis form ``[R e_x, R e_y]`` (app. B)
===============  ============  ===========================================================

Spaces and units. World: cm, y up (``gfnn.motion`` convention, +x = the character's left
at yaw 0, forward +z). The *character frame* at frame t has its origin at the root joint
(``Hips``) projected on the ground (y = 0) and its yaw ``psi_t`` from the facing direction
(:func:`facing_yaw`); ``psi = 0`` faces +z, positive yaw turns left (towards +x). Character
space is ``R_y(-psi_t) (p - root_t)``: x = left, y = up, z = forward. The thesis's planar
vectors have "the forward direction ... the positive x axis", so a planar vector here is
``(forward, left) = (z, x)`` of character space; eq. 4.2 (``A = atan2(r_y, r_x)``) then holds
literally, with A > 0 a request to turn left.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from gfnn.data.layout import FeatureLayout
from gfnn.motion import quat as Q
from gfnn.motion.procedural.skeleton_dog import DOG_JOINTS, DOG_PARENTS

__all__ = [
    "LocomotionSpec",
    "LocomotionFeatures",
    "input_layout",
    "output_layout",
    "facing_yaw",
    "character_frames",
    "world_to_char",
    "char_to_world",
    "planar",
    "unplanar",
    "yaw_quat",
    "wrap_angle",
    "extract_features",
    "pack_input",
    "unpack_input",
    "unpack_output",
    "pack_output",
    "future_columns",
    "joint_columns",
]


@dataclass(frozen=True)
class LocomotionSpec:
    """Sizes, rate and the skeleton roles the features need (defaults: thesis §4.2 + dog).

    ``spine``: (back, front) joint pairs and ``lateral``: (left, right) pairs that define
    the facing direction; ``feet``: the four foot end joints (MANN gating, contacts).
    """

    past: int = 6            # TP
    future: int = 6          # TF
    step: int = 4            # TS (frames)
    fps: float = 24.0
    joint_names: tuple[str, ...] = DOG_JOINTS
    parents: tuple[int, ...] = DOG_PARENTS
    root: str = "Hips"
    spine: tuple[tuple[str, str], ...] = (("Hips", "Spine1"),)
    lateral: tuple[tuple[str, str], ...] = (("LeftUpLeg", "RightUpLeg"), ("LeftArm", "RightArm"))
    feet: tuple[str, ...] = ("LeftHandSite", "RightHandSite", "LeftFootSite", "RightFootSite")
    facing_window_s: float = 0.25  # centred box smoothing of the facing vector

    def __post_init__(self):
        for name in ("past", "future", "step"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"LocomotionSpec.{name} must be >= 1, got {getattr(self, name)}")
        if not self.fps > 0:
            raise ValueError(f"LocomotionSpec.fps must be > 0, got {self.fps}")
        if len(self.joint_names) != len(self.parents):
            raise ValueError("LocomotionSpec: joint_names and parents differ in length")
        names = set(self.joint_names)
        used = [self.root, *self.feet, *(n for p in self.spine for n in p),
                *(n for p in self.lateral for n in p)]
        missing = sorted({n for n in used if n not in names})
        if missing:
            raise ValueError(f"LocomotionSpec: roles name joints not in joint_names: {missing}")
        if not self.spine and not self.lateral:
            raise ValueError("LocomotionSpec: give spine and/or lateral pairs for the facing")

    # -- derived sizes ---------------------------------------------------------------
    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @property
    def num_traj(self) -> int:
        """Input trajectory samples TP + TF (i = -TP .. TF-1)."""
        return self.past + self.future

    @property
    def dt(self) -> float:
        return 1.0 / self.fps

    @property
    def past_frames(self) -> int:
        """Frames of history the input needs (TP TS)."""
        return self.past * self.step

    @property
    def future_frames(self) -> int:
        """Frames of future the input trajectory spans ((TF-1) TS)."""
        return (self.future - 1) * self.step

    def index(self, name: str) -> int:
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise KeyError(f"joint {name!r} not in the spec's skeleton") from None

    def to_dict(self) -> dict:
        d = asdict(self)
        d["joint_names"] = list(self.joint_names)
        d["parents"] = list(self.parents)
        d["spine"] = [list(p) for p in self.spine]
        d["lateral"] = [list(p) for p in self.lateral]
        d["feet"] = list(self.feet)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> LocomotionSpec:
        d = dict(d)
        for k in ("joint_names", "feet"):
            if k in d:
                d[k] = tuple(str(v) for v in d[k])
        if "parents" in d:
            d["parents"] = tuple(int(v) for v in d["parents"])
        for k in ("spine", "lateral"):
            if k in d:
                d[k] = tuple((str(a), str(b)) for a, b in d[k])
        return cls(**d)


def input_layout(spec: LocomotionSpec | None = None) -> FeatureLayout:
    """Input blocks of §4.2 (210 columns for the default spec)."""
    s = spec or LocomotionSpec()
    return FeatureLayout([
        ("traj_pos", 2 * s.num_traj),
        ("traj_dir", 2 * s.num_traj),
        ("joint_pos", 3 * s.num_joints),
        ("joint_vel", 3 * s.num_joints),
    ])


def output_layout(spec: LocomotionSpec | None = None) -> FeatureLayout:
    """Output blocks of §4.2 (351 columns for the default spec)."""
    s = spec or LocomotionSpec()
    return FeatureLayout([
        ("root_disp", 2),
        ("root_turn", 1),
        ("traj_pos", 2 * s.future),
        ("traj_dir", 2 * s.future),
        ("joint_pos", 3 * s.num_joints),
        ("joint_vel", 3 * s.num_joints),
        ("joint_rot", 6 * s.num_joints),
    ])


# ---------------------------------------------------------------------------------------
# frames of reference
# ---------------------------------------------------------------------------------------
def wrap_angle(a):
    """Angles wrapped to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def yaw_quat(yaw) -> np.ndarray:
    """Quaternions (..., 4) xyzw of a rotation by ``yaw`` about +y."""
    h = 0.5 * np.asarray(yaw, dtype=np.float64)
    z = np.zeros_like(h)
    return np.stack([z, np.sin(h), z, np.cos(h)], axis=-1)


def world_to_char(v, yaw) -> np.ndarray:
    """Rotate world vectors (..., 3) by ``-yaw`` about +y (``yaw`` broadcasts over ``...``
    without the last axis)."""
    v = np.asarray(v, dtype=np.float64)
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.empty(np.broadcast_shapes(v.shape, np.shape(c) + (3,)))
    out[..., 0] = c * v[..., 0] - s * v[..., 2]
    out[..., 1] = v[..., 1]
    out[..., 2] = s * v[..., 0] + c * v[..., 2]
    return out


def char_to_world(v, yaw) -> np.ndarray:
    """Inverse of :func:`world_to_char` (rotate by ``+yaw`` about +y)."""
    return world_to_char(v, -np.asarray(yaw))


def planar(v) -> np.ndarray:
    """Character-space (..., 3) -> planar (..., 2) ``(forward, left) = (z, x)``."""
    v = np.asarray(v)
    return np.stack([v[..., 2], v[..., 0]], axis=-1)


def unplanar(p, height=0.0) -> np.ndarray:
    """Planar (..., 2) ``(forward, left)`` -> character space (..., 3) ``(left, height, forward)``."""
    p = np.asarray(p, dtype=np.float64)
    h = np.broadcast_to(np.asarray(height, dtype=np.float64), p.shape[:-1])
    return np.stack([p[..., 1], h, p[..., 0]], axis=-1)


def facing_yaw(global_positions: np.ndarray, spec: LocomotionSpec | None = None) -> np.ndarray:
    """Unwrapped facing yaw (T,) of a clip (radians, 0 = +z, + = towards +x / left).

    The facing vector is the horizontal projection of the sum of the unit ``spine``
    vectors (back -> front) and, for each unit ``lateral`` vector (left - right), of
    ``lateral x up`` (which points forward in the y-up right-handed frame), smoothed by a
    centred box of ``facing_window_s`` seconds (positions-only data jitters); the rule of
    :func:`gfnn.motion.dataset.facing_directions`, which computes it.
    """
    from gfnn.motion.dataset import facing_directions

    s = spec or LocomotionSpec()
    g = np.asarray(global_positions, dtype=np.float64)
    acc = facing_directions(g, [(s.index(a), s.index(b)) for a, b in s.spine],
                            [(s.index(a), s.index(b)) for a, b in s.lateral], s.fps,
                            s.facing_window_s)
    yaw = np.arctan2(acc[:, 0], acc[:, 2])
    return np.unwrap(yaw)


def character_frames(global_positions: np.ndarray, spec: LocomotionSpec | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """``(root (T, 3) on the ground (y = 0), yaw (T,))`` of every frame."""
    s = spec or LocomotionSpec()
    g = np.asarray(global_positions, dtype=np.float64)
    root = g[:, s.index(s.root)].copy()
    root[:, 1] = 0.0
    return root, facing_yaw(g, s)


# ---------------------------------------------------------------------------------------
# feature extraction from a clip
# ---------------------------------------------------------------------------------------
@dataclass
class LocomotionFeatures:
    """Examples of one clip: ``x`` (N, D_in), ``y`` (N, D_out) and the frame ``t`` (N,) of
    each (x describes frame t, y frame t + 1); ``root``/``yaw`` of every clip frame."""

    x: np.ndarray
    y: np.ndarray
    frames: np.ndarray
    root: np.ndarray
    yaw: np.ndarray
    name: str = ""
    extra: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.x.shape[0])


def _check_clip(global_positions, global_rotations, spec):
    g = np.asarray(global_positions, dtype=np.float64)
    if g.ndim != 3 or g.shape[1:] != (spec.num_joints, 3):
        raise ValueError(f"global positions must have shape (T, {spec.num_joints}, 3), got {g.shape}")
    q = np.asarray(global_rotations, dtype=np.float64)
    if q.shape != g.shape[:2] + (4,):
        raise ValueError(f"global rotations must have shape {g.shape[:2] + (4,)}, got {q.shape}")
    if not (np.isfinite(g).all() and np.isfinite(q).all()):
        raise ValueError("clip contains NaN or Inf")
    return g, q


def extract_features(motion_or_positions, global_rotations: np.ndarray | None = None,
                     spec: LocomotionSpec | None = None, name: str = "") -> LocomotionFeatures:
    """(x, y) examples of a clip, eq. §4.2, vectorised over frames.

    Accepts a :class:`gfnn.motion.Motion` (in the internal convention: cm, y up, at
    ``spec.fps``, joints in ``spec.joint_names`` order) or arrays ``(global_positions (T,
    J, 3), global_rotations (T, J, 4))``. Frames t with ``TP TS <= t`` and ``t + 1 + (TF -
    1) TS <= T - 1`` give examples; a clip shorter than that gives none.
    """
    s = spec or LocomotionSpec()
    if global_rotations is None:
        m = motion_or_positions
        if abs(m.fps - s.fps) > 1e-6 * s.fps:
            raise ValueError(f"clip {m.name!r} is at {m.fps} fps, the features need {s.fps}: resample first")
        if list(m.skeleton.names) != list(s.joint_names):
            raise ValueError(f"clip {m.name!r}: joints {m.skeleton.names[:5]}... differ from the spec's")
        grot, gpos = m.global_transforms()
        name = name or m.name
    else:
        gpos, grot = motion_or_positions, global_rotations
    g, q = _check_clip(gpos, grot, s)
    T, J = g.shape[:2]
    root, yaw = character_frames(g, s)
    P, F, TS = s.past, s.future, s.step
    t0, t1 = P * TS, T - 2 - (F - 1) * TS  # inclusive range of valid t
    if t1 < max(t0, 1):
        e = np.zeros((0,), np.int64)
        return LocomotionFeatures(np.zeros((0, input_layout(s).size), np.float32),
                                  np.zeros((0, output_layout(s).size), np.float32), e, root, yaw, name)
    t = np.arange(max(t0, 1), t1 + 1)
    N = len(t)
    vel = np.zeros_like(g)
    vel[1:] = (g[1:] - g[:-1]) * s.fps

    def traj(tc, offsets):
        # tc (N,), offsets (K,) -> planar pos (N, K, 2), dir (N, K, 2) relative to frame tc
        idx = tc[:, None] + offsets[None, :]
        d = root[idx] - root[tc][:, None]
        pos = planar(world_to_char(d, yaw[tc][:, None]))
        dpsi = yaw[idx] - yaw[tc][:, None]
        dirs = np.stack([np.cos(dpsi), np.sin(dpsi)], axis=-1)
        return pos, dirs

    def joints(tc):
        yw = yaw[tc][:, None]
        jp = world_to_char(g[tc] - root[tc][:, None], yw)
        jv = world_to_char(vel[tc], yw)
        return jp, jv

    in_off = np.arange(-P, F) * TS
    ip, idr = traj(t, in_off)
    jp, jv = joints(t)
    x = pack_input(ip, idr, jp, jv)

    tn = t + 1
    out_off = np.arange(0, F) * TS
    op, odr = traj(tn, out_off)
    jpn, jvn = joints(tn)
    qc = Q.qmul(Q.qinv(yaw_quat(yaw[tn]))[:, None], q[tn])
    rot6 = Q.q_to_6d(qc)
    disp = planar(world_to_char(root[tn] - root[t], yaw[t]))
    turn = wrap_angle(yaw[tn] - yaw[t])
    y = pack_output(disp, turn, op, odr, jpn, jvn, rot6)
    return LocomotionFeatures(x.astype(np.float32), y.astype(np.float32), t, root, yaw, name)


# ---------------------------------------------------------------------------------------
# packing / unpacking (batched; the controller uses these)
# ---------------------------------------------------------------------------------------
def pack_input(traj_pos, traj_dir, joint_pos, joint_vel) -> np.ndarray:
    """(..., TP+TF, 2), (..., TP+TF, 2), (..., J, 3), (..., J, 3) -> (..., D_in)."""
    parts = [np.asarray(a, dtype=np.float64) for a in (traj_pos, traj_dir, joint_pos, joint_vel)]
    lead = parts[0].shape[:-2]
    return np.concatenate([p.reshape(lead + (-1,)) for p in parts], axis=-1)


def unpack_input(x, spec: LocomotionSpec | None = None) -> dict[str, np.ndarray]:
    """(..., D_in) -> dict of the input blocks, reshaped (points/joints, components)."""
    s = spec or LocomotionSpec()
    lay = input_layout(s)
    x = np.asarray(x)
    lead = x.shape[:-1]
    return {
        "traj_pos": lay.block(x, "traj_pos").reshape(lead + (s.num_traj, 2)),
        "traj_dir": lay.block(x, "traj_dir").reshape(lead + (s.num_traj, 2)),
        "joint_pos": lay.block(x, "joint_pos").reshape(lead + (s.num_joints, 3)),
        "joint_vel": lay.block(x, "joint_vel").reshape(lead + (s.num_joints, 3)),
    }


def pack_output(root_disp, root_turn, traj_pos, traj_dir, joint_pos, joint_vel, joint_rot) -> np.ndarray:
    """The seven output parts -> (..., D_out) (inverse of :func:`unpack_output`)."""
    rd = np.asarray(root_disp, dtype=np.float64)
    lead = rd.shape[:-1]
    parts = [rd, np.asarray(root_turn, dtype=np.float64).reshape(lead + (1,))]
    parts += [np.asarray(a, dtype=np.float64).reshape(lead + (-1,))
              for a in (traj_pos, traj_dir, joint_pos, joint_vel, joint_rot)]
    return np.concatenate(parts, axis=-1)


def unpack_output(y, spec: LocomotionSpec | None = None) -> dict[str, np.ndarray]:
    """(..., D_out) -> dict: root_disp (..., 2), root_turn (...,), traj_pos/dir (..., TF, 2),
    joint_pos/vel (..., J, 3), joint_rot (..., J, 6)."""
    s = spec or LocomotionSpec()
    lay = output_layout(s)
    y = np.asarray(y)
    lead = y.shape[:-1]
    return {
        "root_disp": lay.block(y, "root_disp"),
        "root_turn": lay.block(y, "root_turn")[..., 0],
        "traj_pos": lay.block(y, "traj_pos").reshape(lead + (s.future, 2)),
        "traj_dir": lay.block(y, "traj_dir").reshape(lead + (s.future, 2)),
        "joint_pos": lay.block(y, "joint_pos").reshape(lead + (s.num_joints, 3)),
        "joint_vel": lay.block(y, "joint_vel").reshape(lead + (s.num_joints, 3)),
        "joint_rot": lay.block(y, "joint_rot").reshape(lead + (s.num_joints, 6)),
    }


def future_columns(spec: LocomotionSpec | None = None) -> list[int]:
    """Input columns of the future trajectory positions ``r^t_0 .. r^t_{TF-1}`` (2 TF
    columns, point-major (forward, left)) - what eq. 4.1-4.2 read."""
    s = spec or LocomotionSpec()
    off = input_layout(s).offset("traj_pos") + 2 * s.past
    return list(range(off, off + 2 * s.future))


def joint_columns(block: str, joints: Sequence[str], spec: LocomotionSpec | None = None,
                  layout: str = "input") -> list[int]:
    """Columns of the 3-vectors of ``joints`` in ``block`` (``joint_pos``/``joint_vel``)."""
    s = spec or LocomotionSpec()
    lay = input_layout(s) if layout == "input" else output_layout(s)
    off = lay.offset(block)
    return [off + 3 * s.index(n) + c for n in joints for c in range(3)]
