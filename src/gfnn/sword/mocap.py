"""Sword takes from two-actor motion capture (thesis §5.6.2, lines 3644-3700).

The thesis records one actor as the character and one as the player, with both swords
tracked. :func:`take_from_motion` turns such a capture, as BVH clips read by
:func:`gfnn.motion.load_bvh`, into a :class:`~gfnn.sword.take.SwordTake`:

1. **Rate and units.** Both clips are resampled to the sword data's 30 fps (§5.6.5;
   :meth:`Motion.resample`: slerp of rotations) and scaled to centimetres (``units="m"``:
   x 100). The clips are cut to the shorter one; they must start together (one capture
   session, one clock).
2. **Joints.** The character keeps ``joints`` (default: all of its joints); a joint left out
   hands its children to its nearest kept ancestor, with rest offsets taken from the rest
   pose. The sword features are sized for 25 joints (:class:`~gfnn.sword.features.SwordSpec`),
   among them the chest :data:`~gfnn.sword.features.CHEST` and the sword as two joints,
   :data:`~gfnn.sword.take.SWORD_HILT` and its child :data:`~gfnn.sword.take.SWORD_TIP`:
   ``hilt``/``tip``/``chest`` name the rig's joints that play those parts (renamed).
3. **The character frame** (module docstring of :mod:`gfnn.sword.take`): fixed for the take,
   origin on the floor (``y = 0`` of the capture) under the character's body centroid (the
   mean over the take of its joints other than the sword's: a rig whose root joint is a
   marker on the floor is centred on the body all the same), ``+z`` the horizontal direction
   from that centroid to the player's (the player clip's joints other than its sword's, or
   its sword when that is all it has): the character faces the player; ``+x`` its left.
   Without a player clip (an attack clip on its own), ``forward`` names the capture axis the
   character faces. ``meta["frame"]`` records the transform: a capture point ``p`` is
   ``R_y(yaw_deg) (p - origin_cm)`` in the take (cm).
4. **The player's sword**: two joints of the player clip (``player_hilt``, ``player_tip``),
   in the same frame; a frame where either is not finite is untracked.
5. **Strikes** (optional): :func:`read_strikes` reads ``label,windup_s,cut_s,end_s`` rows.

The capture's axes must be y up (as BVH usually is); a clip whose root stays far below or
above the floor is not checked here.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

from gfnn.behaviour.directions import DISPLAY, LABELS, parse_direction
from gfnn.fsutil import read_csv_rows
from gfnn.motion import quat as Q
from gfnn.motion.skeleton import Motion, Skeleton
from gfnn.sword.features import CHEST
from gfnn.sword.take import FPS, KINDS, SWORD_HILT, SWORD_TIP, Strike, SwordTake, SwordTakeError

__all__ = ["take_from_motion", "read_strikes", "subset_skeleton", "height_problem", "FORWARD_AXES",
           "PLAUSIBLE_HEIGHT_CM"]

#: ``forward`` choices: the capture axis the character faces when no player clip gives it.
FORWARD_AXES: dict[str, tuple[float, float, float]] = {
    "+z": (0.0, 0.0, 1.0), "-z": (0.0, 0.0, -1.0), "+x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0)}


#: A fighter's height (the body's vertical extent at the first frame, cm) outside this range is
#: not a person's: the take's ``units`` are probably wrong.
PLAUSIBLE_HEIGHT_CM: tuple[float, float] = (50.0, 300.0)


def height_problem(take: SwordTake, where: str | None = None) -> str | None:
    """What looks wrong with a converted take's length unit, or ``None``: the vertical extent
    of the character's body (its joints other than the sword's) at the first frame against
    :data:`PLAUSIBLE_HEIGHT_CM` (a cm clip read as metres is 100 times too tall)."""
    body = [i for i, n in enumerate(take.skeleton.names) if n not in (SWORD_HILT, SWORD_TIP)]
    y = take.positions[0, body, 1]
    h = float(y.max() - y.min())
    lo, hi = PLAUSIBLE_HEIGHT_CM
    if lo <= h <= hi:
        return None
    hint = "is the clip in metres? pass --units m" if h < lo else "is the clip in cm read as metres (--units cm)?"
    return f"{where or take.name}: the character is {h:.4g} cm tall at its first frame (a person: 100-200): {hint}"


def subset_skeleton(sk: Skeleton, keep: Sequence[int]) -> Skeleton:
    """The skeleton of joints ``keep`` (indices in ``sk``, parents before children, joint 0 the
    root): each joint's parent is its nearest kept ancestor, its offset the rest-pose
    difference to it (rest rotations are the identity in a BVH)."""
    keep = [int(k) for k in keep]
    if keep[0] != 0:
        raise ValueError(f"the root joint {sk.names[0]!r} must be kept (it carries the root motion)")
    pos = sk.rest_global_positions()
    pos[0] = 0.0                      # (that function puts the root at its offset, its children not)
    new = {old: i for i, old in enumerate(keep)}
    parents, offsets = [-1], [sk.offsets[0]]
    for old in keep[1:]:
        p = int(sk.parents[old])
        while p >= 0 and p not in new:
            p = int(sk.parents[p])
        parents.append(new[p])
        offsets.append(pos[old] - pos[keep[new[p]]])
    return Skeleton([sk.names[k] for k in keep], np.array(parents), np.array(offsets))


def _joint(sk: Skeleton, name: str, what: str, src: str) -> int:
    if name not in sk.names:
        raise SwordTakeError(f"{src}: no joint {name!r} for {what} (joints: {', '.join(sk.names)})")
    return sk.names.index(name)


def _yaw_to_z(direction: np.ndarray) -> np.ndarray:
    """The rotation about y (xyzw) that turns the horizontal ``direction`` into ``+z``."""
    a = math.atan2(float(direction[0]), float(direction[2]))   # heading of direction, from +z toward +x
    return np.array([0.0, math.sin(-a / 2), 0.0, math.cos(-a / 2)])


def read_strikes(path: str | Path, fps: float = FPS, frames: int | None = None) -> list[Strike]:
    """``label,windup_s,cut_s,end_s`` rows (header required; seconds from the clip's first
    frame; ``label`` a strike direction such as ``Up-right``) -> strikes at ``fps``, sorted by
    windup; strikes may touch but not overlap. Errors name the file and line."""
    cols = ("label", "windup_s", "cut_s", "end_s")
    rows = read_csv_rows(path, cols, error=SwordTakeError, hint="add that header row above the strikes")
    out = []
    for line, r in rows:
        try:
            w, c, e = (float(r[k]) for k in cols[1:])
        except (TypeError, ValueError):
            raise SwordTakeError(f"{path}: line {line}: windup_s, cut_s and end_s must be numbers") from None
        if not all(map(math.isfinite, (w, c, e))) or not 0 <= w <= c <= e:
            raise SwordTakeError(f"{path}: line {line}: need 0 <= windup_s <= cut_s <= end_s, got {w}, {c}, {e}")
        try:
            label = LABELS.index(parse_direction(r["label"] or ""))
        except ValueError:
            label = -1
        if not 0 <= label < len(LABELS) - 1:            # a typo, or No gesture: a strike has a direction
            raise SwordTakeError(f"{path}: line {line}: column 'label': a strike direction, one of "
                                 f"{', '.join(DISPLAY[k] for k in LABELS[:-1])}; got {r['label']!r}")
        s = Strike(label, int(round(w * fps)), int(round(c * fps)), int(round(e * fps)))
        if frames is not None and s.end >= frames:
            raise SwordTakeError(f"{path}: line {line}: the strike ends at {e:g} s, after the clip "
                                 f"({frames / fps:.2f} s long)")
        out.append((s, line, w, e))
    out.sort(key=lambda o: o[0].windup)
    for (s0, l0, w0, e0), (s1, l1, w1, _) in zip(out, out[1:]):
        if s1.windup < s0.end:                           # one sword, one strike at a time
            raise SwordTakeError(f"{path}: line {l1}: the strike from {w1:g} s starts before the one of line {l0} "
                                 f"({w0:g}-{e0:g} s) ends; strikes may touch but not overlap")
    return [o[0] for o in out]


def take_from_motion(character: Motion, player: Motion | None = None, *, player_hilt: str | None = None,
                     player_tip: str | None = None, hilt: str = SWORD_HILT, tip: str = SWORD_TIP,
                     chest: str = CHEST, joints: Sequence[str] | None = None, units: str = "cm",
                     strikes: str | Path | None = None, kind: str = "defence", forward: str = "+z",
                     name: str | None = None) -> SwordTake:
    """A sword take from the character's and the player's capture (see the module docstring).

    ``player_hilt``/``player_tip``: the player clip's sword joints (required with a player);
    ``hilt``/``tip``/``chest``: the character's joints playing :data:`SWORD_HILT`,
    :data:`SWORD_TIP` and :data:`CHEST`; ``joints``: the character joints to keep (names,
    default all); ``kind``: ``defence`` (training data; needs the player) or ``attack``.
    Errors (:class:`SwordTakeError`) name the clip and the joint or field."""
    src = character.name or "character"
    scale = {"cm": 1.0, "m": 100.0}.get(units)
    if scale is None:
        raise SwordTakeError(f"units must be 'cm' or 'm', got {units!r}")
    if kind not in KINDS:
        raise SwordTakeError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    if player is None and kind == "defence":
        raise SwordTakeError(f"{src}: a defence take needs the player's clip (its sword is what the character "
                             "defends against)")
    if forward not in FORWARD_AXES:
        raise SwordTakeError(f"forward must be one of {', '.join(FORWARD_AXES)}, got {forward!r}")
    sk = character.skeleton
    roles = {hilt: SWORD_HILT, tip: SWORD_TIP, chest: CHEST}
    for j, role in roles.items():
        _joint(sk, j, f"the {role} role", src)
    names = list(sk.names) if joints is None else list(dict.fromkeys(joints))
    for j in names:
        _joint(sk, j, "--joints", src)
    for j in roles:
        if j not in names:
            raise SwordTakeError(f"{src}: --joints leaves out {j!r}, the {roles[j]} joint; keep it")
    keep = sorted(sk.names.index(j) for j in names)
    if keep[0] != 0:
        raise SwordTakeError(f"{src}: --joints leaves out the root joint {sk.names[0]!r}; keep it")
    sub = subset_skeleton(sk, keep)
    renamed = [roles.get(n, n) for n in sub.names]
    if len(set(renamed)) != len(renamed):
        clash = sorted({n for n in renamed if renamed.count(n) > 1})
        raise SwordTakeError(f"{src}: the rig already has a joint named {', '.join(clash)}, besides the one given "
                             "that role: rename it or give that one the role")
    sub = Skeleton(renamed, sub.parents, sub.offsets * scale)
    if sub.parents[sub.names.index(SWORD_TIP)] != sub.names.index(SWORD_HILT):
        raise SwordTakeError(f"{src}: the tip joint {tip!r} must be the child of the hilt joint {hilt!r} (with the "
                             "joints kept in between left out)")

    char = character.resample(FPS)
    if char.num_frames < 2:
        raise SwordTakeError(f"{src}: fewer than two frames at {FPS:g} fps")
    grot, gpos = char.global_transforms()
    grot, gpos = grot[:, keep], gpos[:, keep] * scale
    T = len(gpos)
    ph = pt = None
    if player is not None:
        psrc = player.name or "player"
        if player_hilt is None or player_tip is None:
            raise SwordTakeError(f"{psrc}: name the player's sword joints (player_hilt, player_tip)")
        ih, it = _joint(player.skeleton, player_hilt, "the player's hilt", psrc), _joint(
            player.skeleton, player_tip, "the player's tip", psrc)
        pl = player.resample(FPS)
        if pl.num_frames < 2:
            raise SwordTakeError(f"{psrc}: the player's clip has fewer than two frames at {FPS:g} fps")
        _, ppos = pl.global_transforms()
        T = min(T, len(ppos))
        body = [j for j in range(len(player.skeleton)) if j not in (ih, it)] or [ih, it]
        ph, pt, pbody = ppos[:T, ih] * scale, ppos[:T, it] * scale, ppos[:T, body] * scale
    gpos, grot = gpos[:T], grot[:T]      # both clips have two frames or more (checked above)
    body = [i for i, n in enumerate(sub.names) if n not in (SWORD_HILT, SWORD_TIP)]
    centre = gpos[:, body].reshape(-1, 3).mean(0)
    origin = np.array([centre[0], 0.0, centre[2]])
    if player is not None:
        d = np.nanmean(pbody.reshape(-1, 3), axis=0) - origin
        d[1] = 0.0
        if not np.isfinite(d).all() or np.linalg.norm(d) < 1.0:
            raise SwordTakeError(f"{src}: the player is not beside the character (their body centroids are "
                                 f"{np.linalg.norm(d):.3g} cm apart horizontally): are both clips of one capture "
                                 "session, in its coordinates?")
    else:
        d = np.asarray(FORWARD_AXES[forward])
    r = _yaw_to_z(d)
    pos = Q.qrot(r, gpos - origin)
    rot = Q.qnormalize(Q.qmul(r, grot))
    if player is not None:
        ph, pt = Q.qrot(r, ph - origin), Q.qrot(r, pt - origin)
        valid = np.isfinite(ph).all(-1) & np.isfinite(pt).all(-1)
        ph, pt = np.where(valid[:, None], ph, np.nan), np.where(valid[:, None], pt, np.nan)
    else:
        ph = pt = np.full((T, 3), np.nan)
        valid = np.zeros(T, dtype=bool)
    st = read_strikes(strikes, FPS, T) if strikes is not None else []
    meta = {"source": "mocap", "character": character.name, "player": None if player is None else player.name,
            "source_fps": character.fps, "units": units, "joints": [sk.names[k] for k in keep],
            "roles": {SWORD_HILT: hilt, SWORD_TIP: tip, CHEST: chest},
            "frame": {"origin_cm": origin.tolist(), "yaw_deg": math.degrees(2 * math.atan2(r[1], r[3])),
                      "forward": "toward the player" if player is not None else forward}}
    return SwordTake(sub, pos, rot, ph, pt, valid, st, kind, FPS, name or character.name or "mocap", meta)
