"""The 27-joint procedural dog (thesis §4.2: J = 27, the topology of the MANN dog data).

Joint names and the parent topology are those of the real dog motion capture
(``../shared/data/dog``); the rest offsets are our own, chosen so that bone lengths and
standing heights are close to the measured body of that dog (``gait_stats.md`` §3:
hip joint 0.39 m, Hips root 0.47 m, trunk hip-to-shoulder 0.48 m, fore chain 0.40 m,
hind chain 0.45 m). Units: centimetres; y up; forward +z; +x is the dog's left.

The rest pose is a square standing pose: every leg bone lies in the leg's sagittal plane
(x constant), which is the plane the leg IK (:mod:`.ik`) bends in.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from gfnn.motion.dog import DOG_JOINTS, DOG_PARENTS

__all__ = [
    "DOG_JOINTS",
    "DOG_PARENTS",
    "FEET",
    "FOOT_JOINTS",
    "LEG_CHAINS",
    "TRUNK_CENTRE_AHEAD_CM",
    "HIPS_REST_HEIGHT_CM",
    "dog_offsets",
    "dog_skeleton",
]

# the real dog's joint names and topology (one declaration, in gfnn.motion.dog)

#: Foot order used by labels and statistics (stats uses LH as the phase reference).
FEET: tuple[str, ...] = ("LF", "RF", "LH", "RH")
FOOT_JOINTS: dict[str, str] = {"LF": "LeftHandSite", "RF": "RightHandSite",
                               "LH": "LeftFootSite", "RH": "RightFootSite"}
#: Per foot: (girdle joint whose rotation is fixed by the trunk, 3 IK joints, site).
LEG_CHAINS: dict[str, tuple[str, str, str, str]] = {
    "LF": ("LeftArm", "LeftForeArm", "LeftHand", "LeftHandSite"),
    "RF": ("RightArm", "RightForeArm", "RightHand", "RightHandSite"),
    "LH": ("LeftUpLeg", "LeftLeg", "LeftFoot", "LeftFootSite"),
    "RH": ("RightUpLeg", "RightLeg", "RightFoot", "RightFootSite"),
}

HIPS_REST_HEIGHT_CM = 46.5
#: The trunk centre (mean of hip and shoulder joints) lies this far ahead of Hips.
TRUNK_CENTRE_AHEAD_CM = 19.0

# (direction, length cm) of each joint's offset from its parent, rest pose, left side;
# lengths are the real dog's bone lengths (gait_stats.md §3), directions our own.
_LEFT_DIRS: dict[str, tuple[tuple[float, float, float], float]] = {
    "Spine": ((0.0, 0.0, 1.0), 0.0),
    "Spine1": ((0.0, -5.2, 18.3), 19.0),
    "Neck": ((0.0, 2.7, 22.1), 22.51),
    "Head": ((0.0, 4.8, 11.2), 14.0),
    "HeadSite": ((0.0, 1.6, 13.1), 17.0),
    "LeftShoulder": ((4.25, -0.6, 20.1), 20.6),
    "LeftArm": ((4.65, -4.0, 5.2), 8.0),
    "LeftForeArm": ((0.0, -11.9, -9.8), 15.2),
    "LeftHand": ((0.0, -16.6, 4.5), 17.8),
    "LeftHandSite": ((0.0, -6.0, 3.7), 7.2),
    "LeftUpLeg": ((4.8, -7.5, -6.05), 10.84),
    "LeftLeg": ((0.0, -12.7, 8.7), 16.0),
    "LeftFoot": ((0.0, -13.1, -11.6), 18.0),
    "LeftFootSite": ((0.0, -10.8, 0.3), 10.8),
    "Tail": ((0.0, -0.5, -6.8), 6.88),
    "Tail1": ((0.0, -9.9, -6.8), 12.0),
    "Tail1Site": ((0.0, -10.4, -6.0), 12.0),
}


def dog_offsets() -> np.ndarray:
    """Rest offsets ``(27, 3)`` in cm (root offset zero; its height is the root channel)."""
    off = np.zeros((len(DOG_JOINTS), 3))
    for j, name in enumerate(DOG_JOINTS):
        if j == 0:
            continue
        key = name.replace("Right", "Left")
        d, length = _LEFT_DIRS[key]
        v = np.asarray(d, dtype=np.float64)
        n = np.linalg.norm(v)
        v = v / n * length if length > 0 else np.zeros(3)
        if name.startswith("Right"):
            v[0] = -v[0]
        off[j] = v
    return off


@lru_cache(maxsize=1)
def _skeleton_cached():
    from gfnn.motion.skeleton import Skeleton

    return Skeleton(list(DOG_JOINTS), np.asarray(DOG_PARENTS), dog_offsets())


def dog_skeleton():
    """A fresh :class:`gfnn.motion.Skeleton` of the procedural dog."""
    return _skeleton_cached().copy()
