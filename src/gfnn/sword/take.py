"""Sword-fighting takes: the character's body and both swords, frame by frame (thesis §5.6.2-5.6.3).

The thesis's animation data (§5.6.2, lines 3644-3700) is two-actor motion capture: one actor
plays the character (a J = 25 joint skeleton), the other the player, and the tips and hilts of
both swords are tracked. Per frame it keeps ``m^t = {p_1..p_J, r_1..r_J, h_1, s_1, h_2, s_2}``
(the text prints ``h_2`` twice; the second is the player's tip ``s_2``).

:class:`SwordTake` holds one take in the **character frame**: centimetres, ``+y`` up, ``+z``
the character's forward (toward the player), ``+x`` the character's *left* (gfnn's
convention, docs/motion.md), origin on the floor under the character's centre of gravity at
rest. The character fights in place (the thesis's "will always stay in the same place"), so
this frame is fixed for the whole take and the output vector needs no root motion.

* ``positions`` ``(T, J, 3)`` and ``rotations`` ``(T, J, 4)`` (xyzw) are *global* joint
  positions and rotations in that frame; the character's sword is part of the skeleton
  (joints :data:`SWORD_HILT` and :data:`SWORD_TIP`), so ``h_1``/``s_1`` are two joints.
* ``player_hilt`` / ``player_tip`` ``(T, 3)``: the player's sword; ``player_valid`` ``(T,)``
  is False where it was not tracked (those samples are NaN).
* ``strikes``: the player's strikes (defence takes) or the character's own (attack clips):
  :class:`Strike` rows with the direction label (an index into
  :data:`gfnn.behaviour.directions.LABELS`) and the wind-up, cut and end frames.
* ``kind``: ``"defence"`` (the training data of the animation model) or ``"attack"``
  (a strike clip replayed by the framework, §5.6.1).

Files are ``.npz`` (:func:`save_npz` / :func:`load_npz`, no pickle); :func:`to_motion` turns a
take into a :class:`~gfnn.motion.Motion` for BVH export and the viewer.
"""

from __future__ import annotations

import io
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gfnn.behaviour.directions import LABELS
from gfnn.fsutil import atomic_write_bytes, read_npz
from gfnn.motion import quat as Q
from gfnn.motion.skeleton import Motion, Skeleton, check_fps

__all__ = ["SWORD_HILT", "SWORD_TIP", "FPS", "KINDS", "Strike", "SwordTake", "SwordTakeError",
           "save_npz", "load_npz", "to_motion"]

#: Joint names of the character's sword in the skeleton (the hilt is the grip point).
SWORD_HILT = "SwordHilt"
SWORD_TIP = "SwordTip"
#: Frame rate of the thesis's sword data (§5.6.5: 30 fps).
FPS = 30.0
KINDS = ("defence", "attack")

_STRIKE_FIELDS = ("label", "windup", "cut", "end")


class SwordTakeError(ValueError):
    """A take (file or arrays) that cannot be used; the message names the file and field."""


@dataclass(frozen=True)
class Strike:
    """One strike: direction ``label`` (index into ``LABELS``) and frames ``windup <= cut <= end``.

    ``windup``: the sword starts to move back; ``cut``: the cutting motion starts; ``end``: the
    cut is over. ``blocked`` is the generator's own outcome where it knows one (None otherwise);
    evaluation re-measures blocks geometrically (:mod:`gfnn.sword.geometry`).
    """

    label: int
    windup: int
    cut: int
    end: int
    blocked: bool | None = None

    def to_dict(self) -> dict:
        return {"label": int(self.label), "windup": int(self.windup), "cut": int(self.cut),
                "end": int(self.end), "blocked": None if self.blocked is None else bool(self.blocked)}


@dataclass
class SwordTake:
    skeleton: Skeleton
    positions: np.ndarray
    rotations: np.ndarray
    player_hilt: np.ndarray
    player_tip: np.ndarray
    player_valid: np.ndarray | None = None
    strikes: list[Strike] = field(default_factory=list)
    kind: str = "defence"
    fps: float = FPS
    name: str = "take"
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        where = f"sword take {self.name!r}"
        j = len(self.skeleton)
        for n in (SWORD_HILT, SWORD_TIP):
            if n not in self.skeleton.names:
                raise SwordTakeError(f"{where}: skeleton has no joint {n!r} (joints: {self.skeleton.names})")
        if self.skeleton.parents[self.joint(SWORD_TIP)] != self.joint(SWORD_HILT):
            raise SwordTakeError(f"{where}: joint {SWORD_TIP!r} must be the child of {SWORD_HILT!r}")
        self.positions = np.asarray(self.positions, dtype=np.float64)
        self.rotations = np.asarray(self.rotations, dtype=np.float64)
        if self.positions.ndim != 3 or self.positions.shape[1:] != (j, 3):
            raise SwordTakeError(f"{where}: positions must have shape (T, {j}, 3), got {self.positions.shape}")
        t = self.positions.shape[0]
        if t < 1:
            raise SwordTakeError(f"{where}: no frames")
        if self.rotations.shape != (t, j, 4):
            raise SwordTakeError(f"{where}: rotations must have shape ({t}, {j}, 4), got {self.rotations.shape}")
        if not (np.isfinite(self.positions).all() and np.isfinite(self.rotations).all()):
            raise SwordTakeError(f"{where}: the character's positions and rotations must be finite")
        n = np.linalg.norm(self.rotations, axis=-1)
        if np.abs(n - 1.0).max() > 1e-3:
            raise SwordTakeError(f"{where}: rotations must be unit quaternions (norms {n.min():.4g}..{n.max():.4g})")
        self.player_hilt = np.asarray(self.player_hilt, dtype=np.float64)
        self.player_tip = np.asarray(self.player_tip, dtype=np.float64)
        for nm in ("player_hilt", "player_tip"):
            if getattr(self, nm).shape != (t, 3):
                raise SwordTakeError(f"{where}: {nm} must have shape ({t}, 3), got {getattr(self, nm).shape}")
        finite = np.isfinite(self.player_hilt).all(-1) & np.isfinite(self.player_tip).all(-1)
        if self.player_valid is None:
            self.player_valid = finite
        self.player_valid = np.asarray(self.player_valid, dtype=bool)
        if self.player_valid.shape != (t,):
            raise SwordTakeError(f"{where}: player_valid must have shape ({t},), got {self.player_valid.shape}")
        if (self.player_valid & ~finite).any():
            f = int(np.flatnonzero(self.player_valid & ~finite)[0])
            raise SwordTakeError(f"{where}: player sword is not finite at frame {f} but marked valid")
        self.fps = check_fps(self.fps, where, error=SwordTakeError)
        if self.kind not in KINDS:
            raise SwordTakeError(f"{where}: kind must be one of {KINDS}, got {self.kind!r}")
        strikes = []
        for i, s in enumerate(self.strikes):
            if isinstance(s, dict):
                try:
                    s = Strike(**s)
                except TypeError as e:
                    raise SwordTakeError(f"{where}: strike {i}: {e}") from None
            if not 0 <= int(s.label) < len(LABELS):
                raise SwordTakeError(f"{where}: strike {i}: label {s.label} outside [0, {len(LABELS) - 1}]")
            if not 0 <= s.windup <= s.cut <= s.end < t:
                raise SwordTakeError(f"{where}: strike {i}: frames must satisfy 0 <= windup <= cut <= end < {t}, "
                                     f"got {s.windup}, {s.cut}, {s.end}")
            strikes.append(s)
        self.strikes = strikes

    # ------------------------------------------------------------------ access
    @property
    def num_frames(self) -> int:
        return int(self.positions.shape[0])

    def __len__(self) -> int:
        return self.num_frames

    def joint(self, name: str) -> int:
        try:
            return self.skeleton.names.index(name)
        except ValueError:
            raise SwordTakeError(f"sword take {self.name!r}: no joint {name!r}") from None

    @property
    def hilt(self) -> np.ndarray:
        """The character's sword hilt ``h_1`` (T, 3)."""
        return self.positions[:, self.joint(SWORD_HILT)]

    @property
    def tip(self) -> np.ndarray:
        """The character's sword tip ``s_1`` (T, 3)."""
        return self.positions[:, self.joint(SWORD_TIP)]

    def slice(self, start: int, stop: int, name: str | None = None) -> SwordTake:
        """Frames ``[start, stop)`` as a new take (strikes wholly inside are kept, shifted)."""
        start, stop = max(0, int(start)), min(self.num_frames, int(stop))
        if stop <= start:
            raise SwordTakeError(f"sword take {self.name!r}: empty slice [{start}, {stop})")
        st = [Strike(s.label, s.windup - start, s.cut - start, s.end - start, s.blocked)
              for s in self.strikes if s.windup >= start and s.end < stop]
        return SwordTake(self.skeleton, self.positions[start:stop], self.rotations[start:stop],
                         self.player_hilt[start:stop], self.player_tip[start:stop],
                         self.player_valid[start:stop], st, self.kind, self.fps,
                         name or f"{self.name}[{start}:{stop}]", dict(self.meta))


# ---------------------------------------------------------------------- files
def _skeleton_arrays(sk: Skeleton) -> dict:
    return {"joint_names": np.array(sk.names), "parents": sk.parents, "offsets": sk.offsets}


def save_npz(take: SwordTake, path: str | os.PathLike) -> Path:
    """Write ``take`` as an ``.npz`` (no pickle: strings as unicode arrays, meta as JSON)."""
    buf = io.BytesIO()
    strikes = np.array([[s.label, s.windup, s.cut, s.end, -1 if s.blocked is None else int(s.blocked)]
                        for s in take.strikes], dtype=np.int64).reshape(-1, 5)
    np.savez_compressed(buf, format=np.array("gfnn-sword-take/1"), positions=take.positions,
                        rotations=take.rotations, player_hilt=take.player_hilt, player_tip=take.player_tip,
                        player_valid=take.player_valid, strikes=strikes, kind=np.array(take.kind),
                        fps=np.array(take.fps), name=np.array(take.name),
                        meta=np.array(json.dumps(take.meta, sort_keys=True)), **_skeleton_arrays(take.skeleton))
    atomic_write_bytes(path, buf.getvalue())
    return Path(path)


def check_take_rate(take: SwordTake) -> None:
    """The sword models run at :data:`FPS` (30, §5.6.5): a take at another rate would feed them
    per-frame velocities of another size; ValueError naming the take."""
    if abs(take.fps - FPS) > 1e-6 * FPS:
        raise ValueError(f"take {take.name!r} is at {take.fps:g} fps; the sword models run at {FPS:g} fps "
                         "(gfnn sword from-bvh resamples a capture to it)")


def load_npz(path: str | os.PathLike) -> SwordTake:
    """Read a take written by :func:`save_npz`; errors name the file and the field."""
    path = Path(path)
    try:
        d = read_npz(path, SwordTakeError, "sword take (.npz)")
    except FileNotFoundError:
        raise SwordTakeError(f"{path}: no such file") from None
    need = ("format", "positions", "rotations", "player_hilt", "player_tip", "player_valid", "strikes",
            "kind", "fps", "joint_names", "parents", "offsets")
    missing = [k for k in need if k not in d]
    if missing:
        raise SwordTakeError(f"{path}: missing field(s) {missing}")
    if str(d["format"]) != "gfnn-sword-take/1":
        raise SwordTakeError(f"{path}: field 'format' is {str(d['format'])!r}, expected 'gfnn-sword-take/1'")
    for k in ("positions", "rotations", "player_hilt", "player_tip", "fps", "parents", "offsets", "strikes"):
        if d[k].dtype.kind not in "fiu":
            raise SwordTakeError(f"{path}: field {k!r} must hold numbers, got dtype {d[k].dtype}")
    if d["fps"].shape != ():
        raise SwordTakeError(f"{path}: field 'fps' must be one number, got shape {d['fps'].shape}")
    if d["player_valid"].dtype != bool:
        raise SwordTakeError(f"{path}: field 'player_valid' must be booleans, got dtype {d['player_valid'].dtype}")
    if d["joint_names"].ndim != 1:
        raise SwordTakeError(f"{path}: field 'joint_names' must be a list of names, got shape {d['joint_names'].shape}")
    if d["parents"].dtype.kind not in "iu":
        raise SwordTakeError(f"{path}: field 'parents' must hold integers, got dtype {d['parents'].dtype}")
    try:
        sk = Skeleton([str(n) for n in d["joint_names"]], d["parents"], d["offsets"])
    except ValueError as e:
        raise SwordTakeError(f"{path}: skeleton fields: {e}") from None
    st = d["strikes"]
    if st.ndim != 2 or st.shape[1] != 5 or st.dtype.kind not in "iu":
        raise SwordTakeError(f"{path}: field 'strikes' must be integers of shape (N, 5), got {st.dtype} {st.shape}")
    strikes = [Strike(int(a), int(b), int(c), int(e), None if f < 0 else bool(f)) for a, b, c, e, f in st]
    try:
        meta = json.loads(str(d["meta"])) if "meta" in d else {}
    except json.JSONDecodeError as e:
        raise SwordTakeError(f"{path}: field 'meta' is not JSON ({e})") from None
    if not isinstance(meta, dict):
        raise SwordTakeError(f"{path}: field 'meta' must be a JSON object, got {type(meta).__name__}")
    try:
        return SwordTake(sk, d["positions"], d["rotations"], d["player_hilt"], d["player_tip"],
                         d["player_valid"], strikes, str(d["kind"]), float(d["fps"]),
                         str(d["name"]) if "name" in d else path.stem, meta)
    except SwordTakeError as e:
        raise SwordTakeError(f"{path}: {e}") from None


def to_motion(take: SwordTake) -> Motion:
    """The character's animation as a :class:`Motion` (local rotations, root translation).

    Local rotations are ``inv(R_parent) R_child``; local translations are the skeleton offsets
    (the root's is its global position), so bone lengths are the skeleton's.
    """
    par = take.skeleton.parents
    g = Q.qnormalize(take.rotations)
    loc = g.copy()
    loc[:, 1:] = Q.qmul(Q.qinv(g[:, par[1:]]), g[:, 1:])
    pos = np.broadcast_to(take.skeleton.offsets, take.positions.shape).copy()
    pos[:, 0] = take.positions[:, 0]
    return Motion(take.skeleton, take.fps, loc, pos, take.name)
