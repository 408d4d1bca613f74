"""Tracked takes from motion capture: head and hand joints as VR devices (thesis §5.4.2).

The thesis notes that full-body mocap of sword fighting "will most definitely contain sword
strikes" but needs every strike delimited and labelled, and that mocap joints do not sit where
VR devices do (lines 2962-2975). :func:`recording_from_motion` does the mechanical part: it
resamples a :class:`~gfnn.motion.Motion` to the recogniser's rate and reads three joints
(default: the first joints whose names contain ``head``, ``hand_l``/``lefthand``,
``hand_r``/``righthand``) as the head and hand devices, in centimetres, in the project's frame
(y up). Labels come from a segments CSV (``start_s,end_s,label``, the label a strike name;
progress linear over each segment) or are all No gesture.

Device orientations. A mocap joint's local axes are the rig's, not a headset's or a
controller's, so each device's rotation is re-expressed against the pose of the first frame:
the device there is given the character's facing (``+z`` forward, ``y`` up; the facing comes
from the left-minus-right offset of the two hand joints' parents, or of the hands themselves,
at frame 0) and keeps its motion relative to it. The head's look direction is then "forward
at frame 0", which holds when the clip starts looking ahead (check it). A recogniser trained
on such takes sees one consistent convention; one trained on other devices (the procedural
players' controllers) sees another, so models should be trained and used on takes of one
source.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np

from gfnn.behaviour.directions import LABELS, parse_direction
from gfnn.fsutil import read_csv_rows
from gfnn.gesture.recording import FPS, NONE, Recording, RecordingError, ramp
from gfnn.motion import quat as Q

_HEAD = ("head",)
_LEFT = ("hand_l", "lefthand", "l_hand", "hand.l", "lhand", "left_hand", "leftwrist", "wrist_l")
_RIGHT = ("hand_r", "righthand", "r_hand", "hand.r", "rhand", "right_hand", "rightwrist", "wrist_r")


def find_joint(names, patterns, what: str) -> int:
    low = [n.lower() for n in names]
    for p in patterns:  # patterns in order of preference, then joints in order
        for i, n in enumerate(low):
            if p in n and not n.endswith(("end", "site", "_end", "top")):
                return i
    raise RecordingError(f"no {what} joint found (looked for {', '.join(patterns)} in {', '.join(names)}); "
                         f"name it explicitly")


def _facing(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Rotation (xyzw) with +z forward, y up, from a left-minus-right vector (y up, +x left)."""
    x = (left - right) * np.array([1.0, 0.0, 1.0])
    n = np.linalg.norm(x)
    if n < 1e-6:
        return np.array([0.0, 0.0, 0.0, 1.0])
    x = x / n
    y = np.array([0.0, 1.0, 0.0])
    z = np.cross(x, y)
    return Q.q_from_matrix(np.stack([x, y, z], -1))


def read_segments(path: str | Path) -> list[tuple[float, float, int]]:
    """``start_s,end_s,label`` rows (header required) -> ``[(start, end, label index)]``."""
    path = Path(path)
    rows = read_csv_rows(path, ("start_s", "end_s", "label"), error=RecordingError,
                         hint="add that header row above the segments")
    out = []
    for i, r in rows:
        try:
            a, b = float(r["start_s"]), float(r["end_s"])
        except (KeyError, TypeError, ValueError):
            raise RecordingError(f"{path}: line {i}: need numeric columns start_s, end_s") from None
        if not (math.isfinite(a) and math.isfinite(b)) or not b > a >= 0:
            raise RecordingError(f"{path}: line {i}: need 0 <= start_s < end_s, got {a}, {b}")
        try:
            k = LABELS.index(parse_direction(r.get("label") or ""))
        except ValueError as exc:
            raise RecordingError(f"{path}: line {i}: column 'label': {exc}") from None
        out.append((a, b, k))
    out.sort()
    for (a0, b0, _), (a1, _, _) in zip(out, out[1:]):
        if a1 < b0:
            raise RecordingError(f"{path}: segments overlap ({a0}-{b0} s and one from {a1} s)")
    return out


def recording_from_motion(motion, head: str | None = None, left: str | None = None, right: str | None = None,
                          fps: float = FPS, units: str = "cm", segments=None, name: str | None = None) -> Recording:
    """A :class:`Recording` of ``motion``'s head and hand joints at ``fps`` (module docstring).

    ``units``: the motion's length unit (``cm`` or ``m``); ``segments``: a path to a segments
    CSV or a list of ``(start_s, end_s, label)``.
    """
    scale = {"cm": 1.0, "m": 100.0}.get(units)
    if scale is None:
        raise RecordingError(f"units must be 'cm' or 'm', got {units!r}")
    if motion.num_frames < 2:
        raise RecordingError(f"{name or motion.name or 'the clip'}: {motion.num_frames} frame(s); a gesture take "
                             "needs at least two")
    names = motion.skeleton.names
    idx = {}
    for key, given, pats in (("head", head, _HEAD), ("left", left, _LEFT), ("right", right, _RIGHT)):
        idx[key] = motion.skeleton.index(given) if given else find_joint(names, pats, key)
    m = motion.resample(fps) if abs(motion.fps - fps) > 1e-6 * fps else motion
    grot, gpos = m.global_transforms()
    sel = [idx["head"], idx["left"], idx["right"]]
    pos = gpos[:, sel] * scale
    rot = grot[:, sel]
    par = motion.skeleton.parents
    lref, rref = (par[idx["left"]], par[idx["right"]])
    lref = lref if lref >= 0 else idx["left"]
    rref = rref if rref >= 0 else idx["right"]
    facing = _facing(gpos[0, lref], gpos[0, rref])
    # device rotation := facing at frame 0, then the joint's own motion since frame 0
    offset = Q.qmul(Q.qinv(rot[0]), np.broadcast_to(facing, rot[0].shape))  # (3, 4)
    rot = Q.qnormalize(Q.qmul(rot, np.broadcast_to(offset, rot.shape)))
    T = len(pos)
    labels = np.full(T, NONE)
    prog = np.zeros(T)
    segs = read_segments(segments) if isinstance(segments, (str, Path)) else list(segments or [])
    end_s = (len(motion.positions) - 1) / motion.fps
    for a, b, _ in segs:   # a segment past the clip's end is a wrong time, not a short gesture
        if b > end_s + 1.0 / motion.fps:
            src = segments if isinstance(segments, (str, Path)) else "segments"
            raise RecordingError(f"{src}: segment {a:g}-{b:g} s ends after the clip ({end_s:.2f} s long): times are "
                                 "seconds from the clip's first frame")
    for a, b, k in segs:  # one entry per labelled gesture
        k = k if isinstance(k, (int, np.integer)) else LABELS.index(parse_direction(k))
        i0, i1 = int(round(a * fps)), min(int(round(b * fps)) + 1, T)
        if i1 - i0 < 2:
            src = segments if isinstance(segments, (str, Path)) else "segments"
            warnings.warn(f"{src}: segment {a:g}-{b:g} s is shorter than two frames at {fps:g} Hz; left out",
                          stacklevel=2)
            continue
        labels[i0:i1] = k
        prog[i0:i1] = ramp(i1 - i0)
    return Recording(pos, rot, labels, prog, fps=fps, name=name or motion.name or "mocap",
                     meta={"source": "mocap", "joints": [names[i] for i in sel], "source_fps": motion.fps,
                           "units": units, "segments": len(segs)})
