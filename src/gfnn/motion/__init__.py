"""Motion foundation: rotations, skeletons, forward kinematics, BVH, real-data loaders.

Conventions (``docs/motion.md``): quaternions x, y, z, w; centimetres; y up; character
forward +z; right-handed (+x is the character's left). BVH files keep their own units in
:func:`load_bvh`; the dataset loaders convert to the internal convention.
"""

from __future__ import annotations

from gfnn.motion import quat
from gfnn.motion.skeleton import Motion, Skeleton, forward_kinematics, mirror_map_from_names

__all__ = [
    "quat",
    "Motion",
    "Skeleton",
    "forward_kinematics",
    "mirror_map_from_names",
    "load_bvh",
    "save_bvh",
    "BVHError",
    "foot_contacts",
]


def __getattr__(name: str):  # lazy: keep ``import gfnn.motion`` light
    if name in ("load_bvh", "save_bvh", "BVHError"):
        from gfnn.motion import bvh

        return getattr(bvh, name)
    if name == "foot_contacts":
        from gfnn.motion.render import foot_contacts

        return foot_contacts
    raise AttributeError(f"module 'gfnn.motion' has no attribute {name!r}")
