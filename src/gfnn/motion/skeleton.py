"""Skeletons, motion clips and forward kinematics (thesis §4.2 data, appendix B rotations).

``gfnn`` internal convention (see ``docs/motion.md``): centimetres, y up, character forward
+z, right-handed (so +x is the character's *left*), quaternions x, y, z, w. A ``Motion``
loaded from a BVH keeps the file's own units and axes; the dataset loaders
(:mod:`gfnn.motion.dog`, :mod:`gfnn.motion.dataset`) convert to the internal convention.

Frames of reference in names: ``rotations``/``positions`` of a :class:`Motion` are LOCAL
(relative to the parent joint); ``global_*`` are world space.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from gfnn.motion import quat as Q

__all__ = ["Skeleton", "Motion", "mirror_map_from_names", "forward_kinematics", "FPS_RANGE", "check_fps",
           "MAX_RESAMPLED_FRAMES"]

#: The frame rates a loader accepts (Hz): mocap, VR tracking and animation all lie well inside;
#: a rate outside is a corrupt or mis-scaled field (a 1e-9 Hz clip resampled to 30 fps would
#: need terabytes).
FPS_RANGE = (1.0, 10_000.0)
#: The most frames :meth:`Motion.resample` makes (about 10 h at 240 fps).
MAX_RESAMPLED_FRAMES = 10_000_000


def check_fps(fps, where: str, field: str = "fps", error: type[ValueError] = ValueError) -> float:
    """``fps`` as a float inside :data:`FPS_RANGE`, else ``error`` (a loader's own ``ValueError``
    subclass) naming ``where`` and ``field``."""
    lo, hi = FPS_RANGE
    try:
        v = float(fps)
    except (TypeError, ValueError):
        raise error(f"{where}: {field} must be a number, got {str(fps)[:40]!r}") from None
    if isinstance(fps, bool) or not (lo <= v <= hi):
        raise error(f"{where}: {field} {str(fps)[:40]} is outside [{lo:g}, {hi:g}] frames per second")
    return v

# (left pattern, right pattern) pairs tried in order when pairing joint names
_LR_RULES: list[tuple[str, str]] = [
    (r"Left", r"Right"),
    (r"left", r"right"),
    (r"LEFT", r"RIGHT"),
    (r"^L_", r"^R_"),
    (r"^l_", r"^r_"),
    (r"_L$", r"_R$"),
    (r"_l$", r"_r$"),
    (r"\.L$", r"\.R$"),
    (r"\.l$", r"\.r$"),
    (r"^L(?=[A-Z])", r"^R(?=[A-Z])"),
]


def _swap_name(name: str, left: str, right: str) -> str | None:
    plain = {"^": "", "$": "", "\\": "", "(?=[A-Z])": ""}

    def lit(p: str) -> str:
        for k, v in plain.items():
            p = p.replace(k, v)
        return p

    if re.search(left, name):
        return re.sub(left, lit(right), name, count=1)
    if re.search(right, name):
        return re.sub(right, lit(left), name, count=1)
    return None


def mirror_map_from_names(names: Sequence[str]) -> np.ndarray:
    """Index of each joint's left/right counterpart (itself for central joints).

    Recognises ``Left``/``Right`` anywhere in the name (also lower/upper case), the prefixes
    ``L_``/``R_`` and ``LFoot``/``RFoot`` style, and the suffixes ``_L``/``_R`` and
    ``.L``/``.R``. The first rule that yields an existing name wins.
    """
    index = {n: i for i, n in enumerate(names)}
    out = np.arange(len(names))
    for i, n in enumerate(names):
        for left, right in _LR_RULES:
            other = _swap_name(n, left, right)
            if other is not None and other in index:
                out[i] = index[other]
                break
    # make it an involution: a pair must map to each other
    bad = out[out] != np.arange(len(names))
    out[bad] = np.nonzero(bad)[0]
    return out


@dataclass
class Skeleton:
    """A joint hierarchy with rest local offsets.

    ``parents[j]`` is the parent index of joint ``j`` (``-1`` for the root, which must be
    joint 0; parents come before children). ``offsets[j]`` is the rest translation of joint
    ``j`` in its parent's frame (the root's is usually zero). ``end_sites`` maps a joint
    index to the offset of a BVH ``End Site`` below it (kept for faithful BVH round trips).
    """

    names: list[str]
    parents: np.ndarray
    offsets: np.ndarray
    end_sites: dict[int, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.names = [str(n) for n in self.names]
        self.parents = np.asarray(self.parents, dtype=np.int64).reshape(-1)
        self.offsets = np.asarray(self.offsets, dtype=np.float64)
        self.end_sites = {int(k): np.asarray(v, dtype=np.float64).reshape(3)
                          for k, v in dict(self.end_sites).items()}
        j = len(self.names)
        if j == 0:
            raise ValueError("Skeleton: needs at least one joint")
        if self.parents.shape != (j,):
            raise ValueError(f"Skeleton: parents has shape {self.parents.shape}, expected ({j},)")
        if self.offsets.shape != (j, 3):
            raise ValueError(f"Skeleton: offsets has shape {self.offsets.shape}, expected ({j}, 3)")
        if len(set(self.names)) != j:
            dup = sorted({n for n in self.names if self.names.count(n) > 1})
            raise ValueError(f"Skeleton: duplicate joint names {dup}")
        if self.parents[0] != -1:
            raise ValueError("Skeleton: joint 0 must be the root (parent -1)")
        for i in range(1, j):
            p = self.parents[i]
            if not 0 <= p < i:
                raise ValueError(
                    f"Skeleton: joint {i} ({self.names[i]!r}) has parent {p}; parents must "
                    "come before children and only joint 0 may be a root")
        if not np.all(np.isfinite(self.offsets)):
            raise ValueError("Skeleton: offsets must be finite")
        for k in self.end_sites:
            if not 0 <= k < j:
                raise ValueError(f"Skeleton: end site on unknown joint {k}")

    @property
    def num_joints(self) -> int:
        return len(self.names)

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of the joint called ``name`` (KeyError naming the known joints)."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no joint {name!r}; joints are {self.names}") from None

    def indices(self, names: Sequence[str]) -> np.ndarray:
        return np.array([self.index(n) for n in names], dtype=np.int64)

    def children(self, j: int) -> list[int]:
        return [int(c) for c in np.nonzero(self.parents == j)[0]]

    def bone_lengths(self) -> np.ndarray:
        """Rest length of the bone ending at each joint, ``(J,)`` (0 for the root)."""
        out = np.linalg.norm(self.offsets, axis=-1)
        out[0] = 0.0
        return out

    def mirror_map(self) -> np.ndarray:
        """Left/right counterpart of each joint from the names (see :func:`mirror_map_from_names`)."""
        return mirror_map_from_names(self.names)

    def is_symmetric(self, axis: int = 0, atol: float = 1e-6) -> bool:
        """Whether the rest offsets are mirror images across the plane normal to ``axis``
        (then :meth:`Motion.mirror` keeps this skeleton's offsets)."""
        s = np.ones(3)
        s[axis] = -1.0
        mm = self.mirror_map()
        return bool(np.allclose(self.offsets, self.offsets[mm] * s, atol=atol))

    def rest_global_positions(self) -> np.ndarray:
        """Global joint positions in the rest pose (identity rotations), ``(J, 3)``."""
        out = np.zeros((len(self), 3))
        for j in range(1, len(self)):
            out[j] = out[self.parents[j]] + self.offsets[j]
        out[0] = self.offsets[0]
        return out

    def copy(self) -> Skeleton:
        return Skeleton(list(self.names), self.parents.copy(), self.offsets.copy(),
                        {k: v.copy() for k, v in self.end_sites.items()})

    def same_topology(self, other: Skeleton) -> bool:
        return self.names == other.names and np.array_equal(self.parents, other.parents)


def forward_kinematics(parents: np.ndarray, rotations: np.ndarray, positions: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Local ``rotations [..., J, 4]`` and ``positions [..., J, 3]`` -> global (rot, pos).

    Loops over joints (parents before children), vectorised over all leading dimensions.
    """
    rotations = np.asarray(rotations, dtype=np.float64)
    positions = np.asarray(positions, dtype=np.float64)
    grot = np.empty_like(rotations)
    gpos = np.empty_like(positions)
    grot[..., 0, :] = rotations[..., 0, :]
    gpos[..., 0, :] = positions[..., 0, :]
    for j in range(1, rotations.shape[-2]):
        p = parents[j]
        grot[..., j, :] = Q.qmul(grot[..., p, :], rotations[..., j, :])
        gpos[..., j, :] = gpos[..., p, :] + Q.qrot(grot[..., p, :], positions[..., j, :])
    return grot, gpos


@dataclass
class Motion:
    """A clip: a skeleton and, per frame, LOCAL joint rotations and translations.

    ``rotations`` ``(T, J, 4)`` are local unit quaternions (x, y, z, w) relative to the
    parent joint's frame; ``positions`` ``(T, J, 3)`` are local translations: the root's is
    its global position, the others are normally the skeleton offsets repeated (BVH position
    channels on non-root joints, or positions-only data, override them per frame).
    """

    skeleton: Skeleton
    fps: float
    rotations: np.ndarray
    positions: np.ndarray
    name: str = ""

    def __post_init__(self) -> None:
        self.fps = float(self.fps)
        if not np.isfinite(self.fps) or self.fps <= 0:
            raise ValueError(f"Motion: fps must be positive, got {self.fps}")
        self.rotations = np.asarray(self.rotations, dtype=np.float64)
        self.positions = np.asarray(self.positions, dtype=np.float64)
        j = len(self.skeleton)
        if self.rotations.ndim != 3 or self.rotations.shape[1:] != (j, 4):
            raise ValueError(f"Motion: rotations has shape {self.rotations.shape}, "
                             f"expected (T, {j}, 4)")
        if self.positions.shape != self.rotations.shape[:2] + (3,):
            raise ValueError(f"Motion: positions has shape {self.positions.shape}, "
                             f"expected {self.rotations.shape[:2] + (3,)}")

    # ------------------------------------------------------------------ basics
    @property
    def num_frames(self) -> int:
        return int(self.rotations.shape[0])

    def __len__(self) -> int:
        return self.num_frames

    @property
    def num_joints(self) -> int:
        return len(self.skeleton)

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame, ``(T - 1) / fps``."""
        return max(self.num_frames - 1, 0) / self.fps

    @property
    def times(self) -> np.ndarray:
        return np.arange(self.num_frames) / self.fps

    def copy(self) -> Motion:
        return Motion(self.skeleton.copy(), self.fps, self.rotations.copy(),
                      self.positions.copy(), self.name)

    @classmethod
    def rest(cls, skeleton: Skeleton, num_frames: int = 1, fps: float = 24.0) -> Motion:
        """A clip holding the rest pose (identity rotations, offsets) for ``num_frames``."""
        rot = Q.identity((num_frames, len(skeleton)))
        pos = np.broadcast_to(skeleton.offsets, (num_frames, len(skeleton), 3)).copy()
        return cls(skeleton, fps, rot, pos)

    # ------------------------------------------------------------------ kinematics
    def global_rotations(self) -> np.ndarray:
        """World rotations ``(T, J, 4)`` by forward kinematics."""
        return forward_kinematics(self.skeleton.parents, self.rotations, self.positions)[0]

    def global_positions(self) -> np.ndarray:
        """World joint positions ``(T, J, 3)`` by forward kinematics (the data's units)."""
        return forward_kinematics(self.skeleton.parents, self.rotations, self.positions)[1]

    def global_transforms(self) -> tuple[np.ndarray, np.ndarray]:
        """``(global_rotations, global_positions)`` computed in one pass."""
        return forward_kinematics(self.skeleton.parents, self.rotations, self.positions)

    @classmethod
    def from_global(cls, skeleton: Skeleton, fps: float, global_positions: np.ndarray,
                    global_rotations: np.ndarray, name: str = "") -> Motion:
        """Inverse kinematics of the hierarchy: world transforms -> local ones.

        ``local_rot[j] = inv(G[p]) G[j]`` and ``local_pos[j] = inv(G[p]) (P[j] - P[p])``;
        the root keeps its world transform. ``Motion.from_global(...).global_positions()``
        returns ``global_positions`` again.
        """
        gpos = np.asarray(global_positions, dtype=np.float64)
        grot = Q.qnormalize(np.asarray(global_rotations, dtype=np.float64))
        par = skeleton.parents
        rot = np.empty_like(grot)
        pos = np.empty_like(gpos)
        rot[:, 0] = grot[:, 0]
        pos[:, 0] = gpos[:, 0]
        inv_par = Q.qinv(grot[:, par[1:]])
        rot[:, 1:] = Q.qmul(inv_par, grot[:, 1:])
        pos[:, 1:] = Q.qrot(inv_par, gpos[:, 1:] - gpos[:, par[1:]])
        return cls(skeleton, fps, rot, pos, name)

    # ------------------------------------------------------------------ editing
    def trim(self, start: int = 0, stop: int | None = None) -> Motion:
        """Frames ``start:stop`` (Python slice semantics)."""
        sl = slice(start, stop)
        return Motion(self.skeleton, self.fps, self.rotations[sl].copy(),
                      self.positions[sl].copy(), self.name)

    def concatenate(self, others: Motion | Sequence[Motion]) -> Motion:
        """This clip followed by ``others`` (same joints and fps; no re-alignment)."""
        if isinstance(others, Motion):
            others = [others]
        for o in others:
            if not self.skeleton.same_topology(o.skeleton):
                raise ValueError("Motion.concatenate: clips have different skeletons")
            if abs(o.fps - self.fps) > 1e-6 * self.fps:
                raise ValueError(f"Motion.concatenate: fps {o.fps} != {self.fps}; resample first")
        clips = [self, *others]
        return Motion(self.skeleton, self.fps,
                      np.concatenate([c.rotations for c in clips]),
                      np.concatenate([c.positions for c in clips]), self.name)

    def resample(self, fps: float) -> Motion:
        """Same clip at ``fps``: slerp of local rotations, lerp of local translations.

        New frames sit at ``k / fps`` for ``0 <= k / fps <= duration`` (the last source
        frame is kept when the duration is a whole number of new frames).
        """
        fps = float(fps)
        if not np.isfinite(fps) or fps <= 0:
            raise ValueError(f"resample: fps must be positive, got {fps}")
        t_src = self.num_frames
        if t_src <= 1:
            return Motion(self.skeleton, fps, self.rotations.copy(), self.positions.copy(),
                          self.name)
        span = (t_src - 1) * fps / self.fps
        if not span < MAX_RESAMPLED_FRAMES:
            raise ValueError(f"resample {self.name or 'clip'!r}: {t_src} frames at {self.fps:g} fps are "
                             f"{span:.3g} frames at {fps:g} fps, more than {MAX_RESAMPLED_FRAMES:,} (is its "
                             "frame rate right?)")
        n = int(np.floor(span + 1e-9)) + 1
        f = np.arange(n) * (self.fps / fps)
        i0 = np.clip(np.floor(f + 1e-9).astype(np.int64), 0, t_src - 1)
        i1 = np.minimum(i0 + 1, t_src - 1)
        a = np.clip(f - i0, 0.0, 1.0)[:, None]
        rot = Q.qslerp(self.rotations[i0], self.rotations[i1], np.broadcast_to(a, (n, self.num_joints)))
        pos = (1.0 - a[..., None]) * self.positions[i0] + a[..., None] * self.positions[i1]
        return Motion(self.skeleton, fps, rot, pos, self.name)

    def mirror(self, axis: str | int = "x", mirror_map: np.ndarray | None = None) -> Motion:
        """Left/right mirror image (data augmentation): reflect ``axis`` and swap sides.

        The world is reflected through the plane normal to ``axis`` (default x, the lateral
        axis of the internal convention); each joint then takes the reflected data of its
        counterpart (``mirror_map``, default from the names). Local rotations are reflected
        by negating the two quaternion vector components other than ``axis``. The skeleton's
        offsets are mirrored the same way, so ``m.mirror().mirror()`` equals ``m``; for a
        symmetric rest pose (:meth:`Skeleton.is_symmetric`) the offsets are unchanged and
        the mirrored clip lives on the same skeleton.
        """
        ax = {"x": 0, "y": 1, "z": 2}[axis] if isinstance(axis, str) else int(axis)
        if ax not in (0, 1, 2):
            raise ValueError(f"mirror: axis must be x, y or z, got {axis!r}")
        mm = self.skeleton.mirror_map() if mirror_map is None else np.asarray(mirror_map)
        par = self.skeleton.parents
        ok = (par[mm][1:] == mm[par[1:]]) if len(par) > 1 else np.array([True])
        if not np.all(ok):
            raise ValueError("mirror: the left/right map does not respect the hierarchy")
        s = np.ones(3)
        s[ax] = -1.0
        qs = np.append(-s, 1.0)  # (x,y,z,w) -> reflect: keep component ax, negate the others
        rot = self.rotations[:, mm] * qs
        pos = self.positions[:, mm] * s
        sk = self.skeleton
        ends = {int(mm[k]): v * s for k, v in sk.end_sites.items()}
        new_sk = Skeleton(list(sk.names), sk.parents.copy(), sk.offsets[mm] * s, ends)
        return Motion(new_sk, self.fps, rot, pos, self.name)

    def with_(self, **changes) -> Motion:
        """A copy with some fields replaced (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)
