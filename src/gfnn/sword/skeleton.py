"""The sword fighter's skeleton: J = 25 joints, the character's sword included (thesis §5.6.3).

The thesis's character is "a skeletal model with J = 25 animated joints" (§5.6.3, lines
3689-3691) and its Table 5-2 (lines 3923-3947) names the bones that carry most of the pose
error: the sword tip bone, the wrists and the elbows. Our rig has those bones:

* sword tip: ``SwordHilt -> SwordTip`` (the sword is a child of the right hand, two joints,
  :data:`~gfnn.sword.take.SWORD_HILT` / :data:`~gfnn.sword.take.SWORD_TIP`);
* wrists: ``LeftForeArm -> LeftHand`` and ``RightForeArm -> RightHand``;
* elbows: ``LeftArm -> LeftForeArm`` and ``RightArm -> RightForeArm``.

Units and axes are gfnn's (docs/motion.md): centimetres, ``+y`` up, facing ``+z``, ``+x`` the
character's *left* (so left-side joints have ``+x`` offsets). The rest pose is a T-pose with
the palms down; proportions are fixed fractions of the standing height (the usual
anthropometric ratios, e.g. shoulder joint at 0.81 h, hip joint at 0.50 h, upper arm 0.186 h,
forearm 0.146 h, thigh 0.232 h, shin 0.229 h), so one function makes every actor.

**The grip.** The character holds the sword with both hands, right hand above the left
(toward the blade). ``SwordHilt`` is the centre of the handle; the sword's local ``+z`` runs
along the blade to the tip. Each fist's centre (:func:`grip_points`) is a fixed palm offset
in its hand's frame (the hand's bone is ``-x`` for the right hand, ``+x`` for the left, the
palm faces ``-y``), and the fists sit :data:`GRIP_SPACING_RATIO` ``* h / 2`` above and below
the hilt along the blade. The handle crosses the palm diagonally: in the hand's frame the
blade leans :data:`GRIP_TILT_DEG` from ``+z`` toward the hand's bone (:func:`handle_in_hand`),
a constant rotation of ``SwordHilt`` relative to ``RightHand`` in every frame. The grip is
derived from the skeleton's offsets alone (the height from the forearm bone), so it survives
:func:`gfnn.sword.take.save_npz` round trips.
"""

from __future__ import annotations

import numpy as np

from gfnn.motion import quat as Q
from gfnn.motion.skeleton import Skeleton
from gfnn.sword.take import SWORD_HILT, SWORD_TIP

__all__ = ["JOINTS", "PARENTS", "TABLE_5_2_BONES", "GRIP_SPACING_RATIO", "GRIP_TILT_DEG",
           "HIPS_HEIGHT_RATIO", "humanoid_skeleton", "grip_points", "grip_geometry", "handle_in_hand"]

#: Joint names, parents before children (joint 0 is the root).
JOINTS: tuple[str, ...] = (
    "Hips", "Spine", "Spine1", "Spine2", "Neck", "Head", "HeadEnd",
    "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand",
    "RightShoulder", "RightArm", "RightForeArm", "RightHand", SWORD_HILT, SWORD_TIP,
    "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase",
    "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase",
)
_PARENT_NAMES: dict[str, str | None] = {
    "Hips": None, "Spine": "Hips", "Spine1": "Spine", "Spine2": "Spine1", "Neck": "Spine2",
    "Head": "Neck", "HeadEnd": "Head",
    "LeftShoulder": "Spine2", "LeftArm": "LeftShoulder", "LeftForeArm": "LeftArm",
    "LeftHand": "LeftForeArm",
    "RightShoulder": "Spine2", "RightArm": "RightShoulder", "RightForeArm": "RightArm",
    "RightHand": "RightForeArm", SWORD_HILT: "RightHand", SWORD_TIP: SWORD_HILT,
    "LeftUpLeg": "Hips", "LeftLeg": "LeftUpLeg", "LeftFoot": "LeftLeg", "LeftToeBase": "LeftFoot",
    "RightUpLeg": "Hips", "RightLeg": "RightUpLeg", "RightFoot": "RightLeg",
    "RightToeBase": "RightFoot",
}
PARENTS: tuple[int, ...] = tuple(-1 if _PARENT_NAMES[n] is None else JOINTS.index(_PARENT_NAMES[n])
                                 for n in JOINTS)

#: Table 5-2's bones as (parent, child) joint names.
TABLE_5_2_BONES: dict[str, tuple[str, str]] = {
    "sword_tip": (SWORD_HILT, SWORD_TIP),
    "left_wrist": ("LeftForeArm", "LeftHand"),
    "right_wrist": ("RightForeArm", "RightHand"),
    "left_elbow": ("LeftArm", "LeftForeArm"),
    "right_elbow": ("RightArm", "RightForeArm"),
}

#: Distance between the two fists' centres along the handle, per cm of height (~10.5 cm).
GRIP_SPACING_RATIO = 0.06
#: The handle crosses the palm diagonally: the blade leans this far from the perpendicular to
#: the hand's bone toward the fingers (degrees), so a straight-ish wrist holds the blade up
#: and forward of the forearm as a real fist does.
GRIP_TILT_DEG = 25.0

# Rest offsets of the left side and the centre line, in units of the height (x left, y up,
# z forward); right-side joints mirror x. The sword's offsets are set separately (cm).
_RATIO: dict[str, tuple[float, float, float]] = {
    "Hips": (0.0, 0.0, 0.0),
    "Spine": (0.0, 0.050, -0.004),
    "Spine1": (0.0, 0.068, -0.002),
    "Spine2": (0.0, 0.068, 0.004),
    "Neck": (0.0, 0.096, -0.004),
    "Head": (0.0, 0.058, 0.010),
    "HeadEnd": (0.0, 0.118, 0.008),
    "LeftShoulder": (0.020, 0.074, 0.002),
    "LeftArm": (0.090, 0.006, -0.004),
    "LeftForeArm": (0.186, 0.0, 0.0),
    "LeftHand": (0.146, 0.0, 0.0),
    "LeftUpLeg": (0.052, -0.030, 0.0),
    "LeftLeg": (0.0, -0.232, 0.0),
    "LeftFoot": (0.0, -0.229, 0.0),
    "LeftToeBase": (0.0, -0.030, 0.075),
}
#: Palm (fist centre) offset from the hand joint in the hand's frame, left hand; height units.
_PALM_RATIO = (0.045, -0.012, 0.0)
#: Height of the Hips joint above the floor in the rest pose, per cm of height.
HIPS_HEIGHT_RATIO = 0.53


def humanoid_skeleton(height_cm: float = 175.0, sword_cm: float = 95.0) -> Skeleton:
    """The 25-joint fighter of standing height ``height_cm`` holding a sword whose tip is
    ``sword_cm`` from the centre of the handle (:data:`JOINTS`, T-pose, facing ``+z``).

    The root offset is zero (the Hips' height, ``HIPS_HEIGHT_RATIO * height_cm`` in the rest
    pose, is the root's position channel). Bone lengths scale with ``height_cm``; the sword
    does not.
    """
    h = float(height_cm)
    if not 50.0 <= h <= 300.0:
        raise ValueError(f"humanoid_skeleton: height_cm must be in [50, 300], got {height_cm}")
    if not 10.0 <= float(sword_cm) <= 300.0:
        raise ValueError(f"humanoid_skeleton: sword_cm must be in [10, 300], got {sword_cm}")
    off = np.zeros((len(JOINTS), 3))
    for j, name in enumerate(JOINTS):
        if name in (SWORD_HILT, SWORD_TIP):
            continue
        key = name.replace("Right", "Left")
        v = np.asarray(_RATIO[key], dtype=np.float64) * h
        if name.startswith("Right"):
            v[0] = -v[0]
        off[j] = v
    right_palm, _, half, _ = _grip(h)
    off[JOINTS.index(SWORD_HILT)] = right_palm - half * handle_in_hand("right")   # down the handle
    off[JOINTS.index(SWORD_TIP)] = (0.0, 0.0, float(sword_cm))
    return Skeleton(list(JOINTS), np.asarray(PARENTS), off)


def handle_in_hand(side: str) -> np.ndarray:
    """Unit direction of the blade in the ``"right"`` or ``"left"`` hand's frame (the hand's
    bone is its ``-x`` / ``+x``; the blade leans :data:`GRIP_TILT_DEG` toward it from ``+z``)."""
    g = np.radians(GRIP_TILT_DEG)
    sx = -1.0 if side == "right" else 1.0
    return np.array([sx * np.sin(g), 0.0, np.cos(g)])


def _grip(h: float) -> tuple[np.ndarray, np.ndarray, float, float]:
    px, py, _ = _PALM_RATIO
    return (np.array([-px * h, py * h, 0.0]), np.array([px * h, py * h, 0.0]),
            0.5 * GRIP_SPACING_RATIO * h, float(np.radians(GRIP_TILT_DEG)))


def grip_geometry(skeleton: Skeleton) -> tuple[np.ndarray, np.ndarray, float, float]:
    """``(right_palm, left_palm, half_spacing, tilt_rad)`` of ``skeleton``'s grip: the fists'
    centres in the right and left hand frames, the distance from the hilt to each fist along
    the blade and the grip tilt. The height is read off the forearm bone (0.146 h), so only the
    skeleton's offsets are needed."""
    h = float(np.linalg.norm(skeleton.offsets[skeleton.index("LeftHand")])) / _RATIO["LeftHand"][0]
    return _grip(h)


def grip_points(skeleton: Skeleton, positions: np.ndarray, rotations: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """Global centres of the left and right fists ``(left, right)``, each ``(..., 3)``, from
    global joint ``positions (..., J, 3)`` and ``rotations (..., J, 4)``."""
    right_palm, left_palm, _, _ = grip_geometry(skeleton)
    lh, rh = skeleton.index("LeftHand"), skeleton.index("RightHand")
    pos = np.asarray(positions, dtype=np.float64)
    rot = np.asarray(rotations, dtype=np.float64)
    left = pos[..., lh, :] + Q.qrot(rot[..., lh, :], np.broadcast_to(left_palm, pos[..., lh, :].shape))
    right = pos[..., rh, :] + Q.qrot(rot[..., rh, :], np.broadcast_to(right_palm, pos[..., rh, :].shape))
    return left, right
