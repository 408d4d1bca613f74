"""Shared helpers of the gesture tests."""

from __future__ import annotations

import numpy as np
import pytest

from gfnn.motion import Motion
from gfnn.motion.skeleton import Skeleton


def _arms(T=30, fps=30.0):
    """A 7-joint rig (head, two arms) whose left hand moves; cm, 30 fps."""
    names = ["Hips", "Spine", "Head", "Arm_L", "Hand_L", "Arm_R", "Hand_R"]
    parents = np.array([-1, 0, 1, 1, 3, 1, 5])
    offsets = np.array([[0, 0, 0], [0, 50, 0], [0, 60, 0], [20, 40, 0], [0, -30, 20], [-20, 40, 0], [0, -30, 20.0]])
    sk = Skeleton(names, parents, offsets)
    m = Motion.rest(sk, T, fps)
    pos = m.positions.copy()
    pos[:, 0] = [0, 100, 0]
    pos[:, 4, 1] += 10 * np.sin(np.arange(T) / 5.0)  # the left hand moves
    return Motion(sk, fps, m.rotations, pos, "arms")



@pytest.fixture
def arms():
    """``arms(T=30, fps=30.0)`` -> a small mocap :class:`Motion` with head and hand joints."""
    return _arms
