"""Shared fixtures for the motion tests: real-data location and small random clips."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from gfnn.motion import Motion, Skeleton
from gfnn.motion import quat as Q


def data_root() -> Path:
    env = os.environ.get("GFNN_DATA")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2].parent / "shared" / "data"


@pytest.fixture
def dog_dir() -> Path:
    d = data_root() / "dog"
    if not d.is_dir():
        pytest.skip(f"real dog data not found at {d} (set GFNN_DATA)")
    return d


@pytest.fixture
def bandai_dir() -> Path:
    d = data_root() / "bvh" / "bandai"
    if not d.is_dir() or not any(d.glob("*.bvh")):
        pytest.skip(f"Bandai Namco BVH files not found at {d} (set GFNN_DATA)")
    return d


def toy_skeleton() -> Skeleton:
    # depth-first joint order (as BVH stores joints)
    names = ["Hips", "Spine", "Head", "LeftArm", "RightArm", "LeftLeg", "LeftFoot",
             "RightLeg", "RightFoot"]
    parents = [-1, 0, 1, 1, 1, 0, 5, 0, 7]
    offsets = [[0, 0, 0], [0, 10, 1], [0, 8, 2], [8, 5, 0], [-8, 5, 0], [6, -2, 0],
               [1, -20, 0.5], [-6, -2, 0], [-1, -20, 0.5]]
    return Skeleton(names, np.array(parents), np.array(offsets, float),
                    {2: np.array([0, 5.0, 0]), 6: np.array([0, 0, 3.0])})


def random_motion(T: int = 9, seed: int = 0, fps: float = 30.0, nonroot_pos: bool = False
                  ) -> Motion:
    rng = np.random.default_rng(seed)
    sk = toy_skeleton()
    J = len(sk)
    rot = Q.qnormalize(rng.normal(size=(T, J, 4)))
    pos = np.broadcast_to(sk.offsets, (T, J, 3)).copy()
    pos[:, 0] = rng.normal(scale=50.0, size=(T, 3))
    if nonroot_pos:
        pos[:, 1] += rng.normal(scale=2.0, size=(T, 3))
    return Motion(sk, fps, rot, pos, "toy")
