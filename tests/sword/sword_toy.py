"""A small kinematic stand-in for sword takes, independent of the procedural generator
(a plain module with a unique name: ``from conftest import ...`` would resolve to whichever
test folder's conftest was imported first)."""

import numpy as np
from scipy.ndimage import gaussian_filter1d

from gfnn.motion import quat as Q
from gfnn.motion.skeleton import Skeleton, forward_kinematics
from gfnn.sword.take import Strike, SwordTake

NAMES = ["Hips", "Spine", "Spine1", "Spine2", "Neck", "Head", "HeadEnd",
         "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand",
         "RightShoulder", "RightArm", "RightForeArm", "RightHand", "SwordHilt", "SwordTip",
         "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase"]
PARENTS = [-1, 0, 1, 2, 3, 4, 5, 3, 7, 8, 9, 3, 11, 12, 13, 14, 15, 0, 17, 18, 19, 0, 21, 22, 23]
OFFSETS = [[0, 95, 0], [0, 10, 0], [0, 12, 0], [0, 12, 0], [0, 15, 0], [0, 8, 0], [0, 15, 0],
           [5, 10, 0], [12, 0, 0], [28, 0, 0], [25, 0, 0],
           [-5, 10, 0], [-12, 0, 0], [-28, 0, 0], [-25, 0, 0], [-5, 0, 5], [0, 0, 90],
           [9, -5, 0], [0, -42, 0], [0, -42, 0], [0, -5, 12], [-9, -5, 0], [0, -42, 0], [0, -42, 0], [0, -5, 12]]


def toy_skeleton() -> Skeleton:
    return Skeleton(NAMES, PARENTS, np.array(OFFSETS, float))


def toy_take(seed: int, frames: int = 240, name: str = "toy") -> SwordTake:
    """Smooth random joint rotations driven by a player's sword sweeping in front."""
    rng = np.random.default_rng(seed)
    sk = toy_skeleton()
    J = len(sk)
    t = np.arange(frames) / 30.0
    # the player's sword: a tip circling in the box in front of the character
    ph = np.stack([30 * np.sin(1.3 * t + seed), 120 + 20 * np.cos(0.9 * t), 110 + 10 * np.sin(0.5 * t)], 1)
    pt = ph + np.stack([40 * np.cos(1.3 * t), 60 * np.sin(1.1 * t + seed), -60 + 0 * t], 1)
    # arms follow the player's tip; the rest sways
    rv = gaussian_filter1d(rng.normal(size=(frames, J, 3)), 6, axis=0) * 0.6
    rv[:, 12, 1] += 0.8 * np.tanh(pt[:, 0] / 40)
    rv[:, 13, 2] += 0.6 * np.tanh((pt[:, 1] - 150) / 40)
    ang = np.linalg.norm(rv, axis=-1)
    axis = rv / np.maximum(ang[..., None], 1e-9)
    loc = Q.q_from_axis_angle(axis, ang)
    lpos = np.broadcast_to(sk.offsets, (frames, J, 3)).copy()
    lpos[:, 0] = [0, 95, 0]
    lpos[:, 0, 0] += 2 * np.sin(t)
    g_rot, g_pos = forward_kinematics(sk.parents, loc, lpos)
    strikes = [Strike(0, 10, 20, 40), Strike(4, 100, 110, 130)] if frames > 140 else []
    return SwordTake(sk, g_pos, g_rot, ph, pt, None, strikes, "defence", 30.0, f"{name}{seed}")
