"""Input and output vectors of the sword animation model (thesis §5.6.3-5.6.4, lines 3703-3800).

Input ``x^t`` (197 = 47 + 6 J with J = 25), declared once as named blocks
(:func:`input_layout`), in the thesis's order:

* ``own_tip``    ``s_1`` at ``t - 2S, t - S, t`` (9): the character's sword tip,
* ``own_dir``    ``q_1`` at the same frames (9): unit vector from the tip toward the hilt
  (the thesis: "a unit vector in the direction of s_i h_i"),
* ``player_tip`` ``s_2`` and ``player_dir`` ``q_2`` (9 + 9): the same for the player's sword,
* ``closest``    ``c_1, c_2`` (6): the closest points of the two blades, ``distance`` ``d`` (1),
* ``player_angles`` ``a_2`` (4): inclination and azimuth (app. B, eq. B.6 as adapted to our y-up frame; it is printed
  z-up: ``theta`` from +y, ``phi = atan2(x, z)``) of the player's hilt and tip seen from the character. The
  thesis does not say from which point; we use the character's chest joint (``Spine2``) at
  frame ``t``.
* ``joint_pos`` ``p_1..p_J`` (75) and ``joint_vel`` ``v_i = p_i^t - p_i^{t-1}`` (75).

``S = 3`` frames at 30 fps (§5.6.3: "a slightly larger step size S = 3").

Output ``y^t`` (300): ``joint_pos`` ``p^{t+1}`` (75), ``joint_vel`` ``v^{t+1}`` (75) and
``joint_rot`` ``r^{t+1}`` (150), each rotation as the rotated x and y unit vectors
(app. B, eq. B.5; :func:`gfnn.motion.quat.q_to_6d`). Positions are in the character frame of
:mod:`gfnn.sword.take` (cm).

Grid coordinates (eq. 5.10): ``gamma_i = clip((s_2i^t - b_i) / h_i, 0, 1)``, the player's
tip in a box of interaction. §5.6.5 gives its size, 120 cm wide, 200 cm tall and 70 cm deep,
but not its origin; :class:`SwordSpec` places it centred on the character (x), from the floor
(y) and ``box_near_cm`` in front of the character (z) — a documented choice of ours. The
thesis's grid is 4 (horizontal) x 4 (vertical) x 2 (depth) experts, all dimensions clamped
(they are positions, not angles). The runtime computes gamma with the built-in ``"minmax"``
gamma function on the raw ``player_tip`` columns at ``t``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gfnn.data.layout import FeatureLayout
from gfnn.motion import quat as Q
from gfnn.sword.geometry import closest_points
from gfnn.sword.take import SwordTake

__all__ = ["SwordSpec", "sword_meta", "input_layout", "output_layout", "take_examples", "build_examples",
           "input_vector", "gamma_columns", "gamma_box", "sword_gamma", "CHEST"]

#: Joint the player-sword angles are measured from (our reading of "from the point of view
#: of the character").
CHEST = "Spine2"


@dataclass(frozen=True)
class SwordSpec:
    """Feature settings (thesis values): step ``S``, the joint count and the box of eq. 5.10."""

    step: int = 3
    joints: int = 25
    box_size_cm: tuple[float, float, float] = (120.0, 200.0, 70.0)   # width, height, depth
    box_near_cm: float = 5.0         # z of the box's near face (protocol: 5th percentile rule)
    grid: tuple[int, int, int] = (4, 4, 2)

    def __post_init__(self) -> None:
        if self.step < 1 or self.joints < 2:
            raise ValueError(f"SwordSpec: step >= 1 and joints >= 2 required, got {self.step}, {self.joints}")
        if any(not s > 0 for s in self.box_size_cm):
            raise ValueError(f"SwordSpec: box sizes must be positive, got {self.box_size_cm}")

    @property
    def history(self) -> int:
        """Frames of history a feature vector needs before ``t`` (``2 S``)."""
        return 2 * self.step

    def to_dict(self) -> dict:
        return {"step": self.step, "joints": self.joints, "box_size_cm": list(self.box_size_cm),
                "box_near_cm": self.box_near_cm, "grid": list(self.grid)}

    @classmethod
    def from_dict(cls, d: dict) -> "SwordSpec":
        """The spec :meth:`to_dict` wrote (a model file's ``meta.sword.spec``)."""
        return cls(step=int(d["step"]), joints=int(d["joints"]), box_size_cm=tuple(float(v) for v in d["box_size_cm"]),
                   box_near_cm=float(d["box_near_cm"]), grid=tuple(int(v) for v in d["grid"]))

    @classmethod
    def of_model(cls, rt) -> "SwordSpec":
        """The spec a defence model was trained with (its file's ``meta.sword.spec``; the thesis's
        when the file does not record one)."""
        d = sword_meta(rt).get("spec")
        return cls.from_dict(d) if d else cls()


def sword_meta(rt) -> dict:
    """What ``gfnn sword train`` recorded in a defence model's file (``meta.sword``: the spec,
    the joint names, the training settings); ``{}`` for a file without it."""
    return ((getattr(rt, "header", None) or {}).get("meta") or {}).get("sword") or {}


def input_layout(spec: SwordSpec = SwordSpec()) -> FeatureLayout:
    j = spec.joints
    return FeatureLayout([("own_tip", 9), ("own_dir", 9), ("player_tip", 9), ("player_dir", 9),
                          ("closest", 6), ("distance", 1), ("player_angles", 4),
                          ("joint_pos", 3 * j), ("joint_vel", 3 * j)])


def output_layout(spec: SwordSpec = SwordSpec()) -> FeatureLayout:
    j = spec.joints
    return FeatureLayout([("joint_pos", 3 * j), ("joint_vel", 3 * j), ("joint_rot", 6 * j)])


def gamma_box(spec: SwordSpec = SwordSpec()) -> tuple[list[float], list[float]]:
    """``(lo, hi)`` of eq. 5.10's box: ``b`` and ``b + h`` in the character frame (cm)."""
    w, h, d = spec.box_size_cm
    lo = [-0.5 * w, 0.0, spec.box_near_cm]
    return lo, [lo[0] + w, lo[1] + h, lo[2] + d]


def gamma_columns(spec: SwordSpec = SwordSpec()) -> list[int]:
    """Input columns of the player's tip at frame ``t`` (the last of its three samples)."""
    off = input_layout(spec).offset("player_tip")
    return [off + 6, off + 7, off + 8]


def sword_gamma(spec: SwordSpec = SwordSpec()):
    """The runtime gamma function of eq. 5.10 (built-in ``"minmax"`` on the raw tip columns)."""
    from gfnn.runtime.gamma import MinMaxGamma

    lo, hi = gamma_box(spec)
    return MinMaxGamma(gamma_columns(spec), lo, hi)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def input_vector(own_hilt, own_tip, player_hilt, player_tip, pos, prev_pos, chest) -> np.ndarray:
    """Batched input assembly.

    ``own_hilt``/``own_tip``/``player_hilt``/``player_tip``: ``(N, 3, 3)`` samples at
    ``t - 2S, t - S, t``; ``pos``/``prev_pos``: ``(N, J, 3)`` joint positions at ``t`` and
    ``t - 1``; ``chest`` ``(N, 3)``. Returns ``x`` ``(N, 47 + 6 J)``.
    """
    n = pos.shape[0]
    q1 = _unit(own_hilt - own_tip)
    q2 = _unit(player_hilt - player_tip)
    c1, c2, d = closest_points(own_hilt[:, -1], own_tip[:, -1], player_hilt[:, -1], player_tip[:, -1])
    ang = Q.to_spherical(np.stack([player_hilt[:, -1], player_tip[:, -1]], 1) - chest[:, None])[..., 1:]
    return np.concatenate([own_tip.reshape(n, 9), q1.reshape(n, 9), player_tip.reshape(n, 9), q2.reshape(n, 9),
                           c1, c2, d[:, None], ang.reshape(n, 4), pos.reshape(n, -1),
                           (pos - prev_pos).reshape(n, -1)], axis=1)


def take_examples(take: SwordTake, spec: SwordSpec = SwordSpec()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(x (N, 197), y (N, 300), frames (N,))`` of one take: an example per frame ``t`` with
    ``t - 2S >= 0`` and ``t + 1 < T`` whose three player samples are all tracked."""
    if len(take.skeleton) != spec.joints:
        raise ValueError(f"take {take.name!r}: skeleton has {len(take.skeleton)} joints, the spec {spec.joints}")
    s = spec.step
    T = take.num_frames
    t = np.arange(max(2 * s, 1), T - 1)
    if t.size == 0:
        raise ValueError(f"take {take.name!r}: {T} frames is too short for step S = {s}")
    hist = np.stack([t - 2 * s, t - s, t], 1)
    ok = take.player_valid[hist].all(1)
    t, hist = t[ok], hist[ok]
    if t.size == 0:
        raise ValueError(f"take {take.name!r}: no frame with a tracked player sword")
    pos = take.positions
    chest = pos[t, take.joint(CHEST)]
    x = input_vector(take.hilt[hist], take.tip[hist], take.player_hilt[hist], take.player_tip[hist],
                     pos[t], pos[t - 1], chest)
    rot6 = Q.q_to_6d(take.rotations[t + 1])
    y = np.concatenate([pos[t + 1].reshape(len(t), -1), (pos[t + 1] - pos[t]).reshape(len(t), -1),
                        rot6.reshape(len(t), -1)], axis=1)
    return x.astype(np.float32), y.astype(np.float32), t


def build_examples(takes: list[SwordTake], spec: SwordSpec = SwordSpec()) -> tuple[np.ndarray, np.ndarray]:
    """Stacked examples of several takes."""
    if not takes:
        raise ValueError("build_examples: no takes")
    parts = [take_examples(tk, spec) for tk in takes]
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])
