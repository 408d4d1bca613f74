"""Tracked VR recordings: head and both hands at a fixed rate, labelled per frame (thesis §5.4.2).

The data-collection environment of §5.4.2 (lines 2962-2997) records, at 90 frames per second,
the position and orientation of the head and both hands, the label of the gesture being
performed and its progress: the participant holds a controller button from the start to the
end of each gesture, and progress is "linearly interpolated between zero and one throughout
the duration of the gesture". Frames outside a gesture carry the *No gesture* label.

:class:`Recording` holds one such take in the scene frame (project convention, docs/motion.md:
centimetres, y up, right-handed, so in a player's own frame, facing +z, **+x is the player's
left**; quaternions ``xyzw``). Labels index :data:`gfnn.behaviour.directions.LABELS` (the eight
strikes, then ``none``), so the recogniser and the behaviour layer share one vocabulary.

A tracked sample may be missing (tracking loss, a dropped frame): its position and rotation
are NaN and its ``valid`` flag is False; everything downstream (body frame, features, the
streaming recogniser) holds the last valid sample instead of propagating NaN.

Files: ``.npz`` written with :func:`save_npz` (no pickle; read with ``allow_pickle=False``)
or a CSV of tracked samples (:func:`load_csv`, the format a VR recorder easily writes:
see ``docs/gesture.md``). Every loader error names the file and the line or field.
"""

from __future__ import annotations

import csv
import io
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gfnn.behaviour.directions import LABELS, NO_GESTURE, parse_direction
from gfnn.fsutil import atomic_write_bytes, read_npz, read_text
from gfnn.motion.skeleton import check_fps

#: Tracked devices, in the order of the ``(T, 3, ...)`` arrays.
DEVICES: tuple[str, ...] = ("head", "left", "right")
#: Label index of *No gesture* (the last of :data:`LABELS`).
NONE: int = LABELS.index(NO_GESTURE)
#: The thesis's capture rate (§5.4.2, line 2965).
FPS = 90.0


class RecordingError(ValueError):
    """A recording file or array that cannot be used; the message names file and field."""


class RecordingWarning(UserWarning):
    """A recording that loads but looks wrong (e.g. its length unit); the message says what to check."""


#: A hand's median distance from the head (cm) outside this range is not a person's reach:
#: an adult's hands sit about 40-70 cm from the head (arms down, guard, strikes).
PLAUSIBLE_REACH_CM: tuple[float, float] = (10.0, 250.0)


def scale_problem(rec: Recording, where: str | None = None) -> str | None:
    """What looks wrong with ``rec``'s length unit, or ``None``: the median distance of the
    hands from the head, which does not depend on where the tracking origin is, against
    :data:`PLAUSIBLE_REACH_CM` (a take in metres read as cm gives about 0.5). ``where`` names
    the take in the message (default: its source file, else its name)."""
    where = where or str(rec.meta.get("source", rec.name))
    both = rec.valid[:, 0:1] & rec.valid[:, 1:]
    if not both.any():
        return None
    d = np.linalg.norm(rec.positions[:, 1:] - rec.positions[:, 0:1], axis=-1)[both]
    reach = float(np.median(d))
    lo, hi = PLAUSIBLE_REACH_CM
    if reach < lo:
        return (f"{where}: the hands are a median {reach:.3g} cm from the head (a person's "
                f"are about 40-70): is the take in metres? pass --units m")
    if reach > hi:
        return (f"{where}: the hands are a median {reach:.3g} cm from the head (a person's "
                f"are about 40-70): is the take in cm read as metres (--units cm), or in mm?")
    return None


@dataclass
class Recording:
    """One labelled take. ``T`` frames at ``fps``.

    positions: (T, 3, 3) float, cm, scene frame, devices in :data:`DEVICES` order.
    rotations: (T, 3, 4) float, unit quaternions xyzw (scene frame).
    labels: (T,) int in ``[0, len(LABELS))``; ``NONE`` outside gestures.
    progress: (T,) float in ``[0, 1]``; 0 where the label is ``NONE``.
    valid: (T, 3) bool, False where a device's sample is missing (its values are NaN).
    meta: JSON-serialisable description (player parameters, generator config, source file).
    """

    positions: np.ndarray
    rotations: np.ndarray
    labels: np.ndarray
    progress: np.ndarray
    fps: float = FPS
    valid: np.ndarray | None = None
    name: str = "recording"
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        where = f"recording {self.name!r}"
        self.positions = np.asarray(self.positions, dtype=np.float64)
        self.rotations = np.asarray(self.rotations, dtype=np.float64)
        self.labels = np.asarray(self.labels)
        self.progress = np.asarray(self.progress, dtype=np.float64)
        if self.positions.ndim != 3 or self.positions.shape[1:] != (3, 3):
            raise RecordingError(f"{where}: positions must have shape (T, 3, 3), got {self.positions.shape}")
        t = self.positions.shape[0]
        if t < 1:
            raise RecordingError(f"{where}: no frames")
        if self.rotations.shape != (t, 3, 4):
            raise RecordingError(f"{where}: rotations must have shape ({t}, 3, 4), got {self.rotations.shape}")
        if self.labels.shape != (t,) or self.progress.shape != (t,):
            raise RecordingError(
                f"{where}: labels and progress must have shape ({t},), got {self.labels.shape} and {self.progress.shape}")
        if not np.issubdtype(self.labels.dtype, np.integer):
            raise RecordingError(f"{where}: labels must be integers (indices into {LABELS}), got {self.labels.dtype}")
        self.labels = self.labels.astype(np.int64)
        if self.labels.min() < 0 or self.labels.max() >= len(LABELS):
            raise RecordingError(f"{where}: labels must lie in [0, {len(LABELS) - 1}], got "
                                 f"[{self.labels.min()}, {self.labels.max()}]")
        if not np.all(np.isfinite(self.progress)) or self.progress.min() < 0 or self.progress.max() > 1:
            raise RecordingError(f"{where}: progress must be finite and in [0, 1]")
        self.fps = check_fps(self.fps, where, error=RecordingError)
        finite = np.isfinite(self.positions).all(-1) & np.isfinite(self.rotations).all(-1)
        if self.valid is None:
            self.valid = finite
        else:
            self.valid = np.asarray(self.valid, dtype=bool)
            if self.valid.shape != (t, 3):
                raise RecordingError(f"{where}: valid must have shape ({t}, 3), got {self.valid.shape}")
            self.valid = self.valid & finite
        norms = np.linalg.norm(self.rotations, axis=-1)
        bad = self.valid & ~(np.abs(norms - 1.0) < 1e-3)
        if bad.any():
            f, d = np.argwhere(bad)[0]
            raise RecordingError(f"{where}: frame {f}, {DEVICES[d]} rotation is not a unit quaternion "
                                 f"(norm {norms[f, d]:.4f})")
        # a missing sample is NaN everywhere, so nothing can read a stale value by accident
        self.positions = np.where(self.valid[..., None], self.positions, np.nan)
        self.rotations = np.where(self.valid[..., None], self.rotations, np.nan)

    def __len__(self) -> int:
        return self.positions.shape[0]

    @property
    def seconds(self) -> float:
        return len(self) / self.fps

    def segments(self) -> list[tuple[int, int, int]]:
        """Maximal runs of one label as ``(label, start, stop)``: :func:`label_runs`."""
        return label_runs(self.labels, self.progress)

    def slice(self, start: int, stop: int) -> "Recording":
        """Frames ``[start, stop)`` as a new recording (labels and progress as they are)."""
        sl = slice(start, stop)
        return Recording(self.positions[sl], self.rotations[sl], self.labels[sl], self.progress[sl],
                         fps=self.fps, valid=self.valid[sl], name=self.name, meta=dict(self.meta))

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {
            "positions": self.positions.astype(np.float32),
            "rotations": self.rotations.astype(np.float32),
            "labels": self.labels.astype(np.int8),
            "progress": self.progress.astype(np.float32),
            "valid": self.valid,
        }


def label_runs(labels, progress=None) -> list[tuple[int, int, int]]:
    """Maximal runs of one label as ``(label, start, stop)`` (stop exclusive). With
    ``progress``, two gestures of one class back to back are split where progress restarts."""
    lab = np.asarray(labels)
    cut = lab[1:] != lab[:-1]
    if progress is not None:
        prog = np.asarray(progress)
        cut |= (lab[1:] != NONE) & (prog[1:] < prog[:-1])
    brk = np.flatnonzero(cut) + 1
    starts = np.concatenate([[0], brk])
    stops = np.concatenate([brk, [len(lab)]])
    return [(int(lab[a]), int(a), int(b)) for a, b in zip(starts, stops)]


def ramp(n: int) -> np.ndarray:
    """Linear progress over a gesture of ``n`` frames: 0 at the first, 1 at the last (§5.4.2);
    a one-frame gesture gets 1."""
    return np.linspace(0.0, 1.0, n) if n > 1 else np.ones(max(n, 0))


def ramps(labels, progress=None) -> np.ndarray:
    """Progress of a label track: :func:`ramp` over every gesture run, 0 in No gesture."""
    out = np.zeros(len(labels))
    for lab, a, b in label_runs(labels, progress):  # per gesture, not per frame
        if lab != NONE:
            out[a:b] = ramp(b - a)
    return out


def progress_from_button(pressed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gesture runs and linear progress from a per-frame button state (§5.4.2).

    Returns ``(run_id, progress)``: ``run_id`` is -1 outside presses and ``0, 1, ...`` for
    each maximal pressed run; progress goes linearly from 0 at the first pressed frame to 1
    at the last (a one-frame press gets 1).
    """
    p = np.asarray(pressed, dtype=bool)
    run = np.full(p.shape, -1, dtype=np.int64)
    prog = np.zeros(p.shape)
    edges = np.diff(np.concatenate([[0], p.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    for k, (a, b) in enumerate(zip(starts, stops)):  # one entry per gesture, not per frame
        run[a:b] = k
        prog[a:b] = ramp(b - a)
    return run, prog


# ------------------------------------------------------------------------------------- files

def save_npz(rec: Recording, path: str | os.PathLike) -> Path:
    """Write ``rec`` as a compressed ``.npz`` (atomic; metadata as a JSON string)."""
    path = Path(path)
    buf = io.BytesIO()
    np.savez_compressed(buf, fps=np.float64(rec.fps), name=np.str_(rec.name),
                        meta=np.str_(json.dumps(rec.meta, sort_keys=True)), **rec.to_arrays())
    atomic_write_bytes(path, buf.getvalue())
    return path


def load_npz(path: str | os.PathLike) -> Recording:
    """Read a recording written by :func:`save_npz` (no pickle)."""
    path = Path(path)
    try:
        z = read_npz(path, RecordingError, "gesture recording (.npz)")
    except FileNotFoundError:
        raise RecordingError(f"{path}: no such file") from None
    need = ("positions", "rotations", "labels", "progress", "valid", "fps")
    missing = [k for k in need if k not in z]
    if missing:
        raise RecordingError(f"{path}: missing field(s) {missing}")
    if z["fps"].shape != () or z["fps"].dtype.kind not in "fiu":
        raise RecordingError(f"{path}: field 'fps' must be one number, got {z['fps'].dtype} of shape {z['fps'].shape}")
    meta = {}
    if "meta" in z:
        try:
            meta = json.loads(str(z["meta"]))
        except ValueError as exc:
            raise RecordingError(f"{path}: field 'meta' is not JSON ({exc})") from None
        if not isinstance(meta, dict):
            raise RecordingError(f"{path}: field 'meta' must be a JSON object, got {type(meta).__name__}")
    try:
        rec = Recording(z["positions"], z["rotations"], z["labels"], z["progress"],
                        fps=float(z["fps"]), valid=z["valid"],
                        name=str(z["name"]) if "name" in z else path.stem, meta=meta)
    except (ValueError, TypeError) as exc:     # RecordingError is a ValueError
        raise RecordingError(f"{path}: {exc}") from None
    return _tracked(rec, path)


def _tracked(rec: Recording, path) -> Recording:
    """``rec``, unless no frame tracks the head and a hand: such a file holds no take."""
    if not (rec.valid[:, 0] & (rec.valid[:, 1] | rec.valid[:, 2])).any():
        raise RecordingError(f"{path}: no frame has a valid head and hand sample ({len(rec)} frames, all "
                             "missing, non-finite or not unit quaternions)")
    return rec


#: CSV columns: time, then per device px py pz qx qy qz qw, then the gesture columns.
CSV_POSE_COLUMNS: tuple[str, ...] = tuple(
    f"{d}_{c}" for d in DEVICES for c in ("px", "py", "pz", "qx", "qy", "qz", "qw"))


def load_csv(path: str | os.PathLike, fps: float | None = None, units: str = "cm") -> Recording:
    """Read a tracked recording from CSV (header row required; docs/gesture.md).

    Columns: ``t`` (seconds, increasing, evenly spaced up to 10 % jitter; resampling is the
    recorder's job), the 21 pose columns of :data:`CSV_POSE_COLUMNS` (an empty cell or
    ``nan`` marks a missing sample), and either ``label`` (a strike name such as ``Up-right``
    or ``none``, with an optional ``progress`` column; if absent, progress is linear over each
    run of one label) or ``button`` (0/1, the data-collection button, with ``label`` naming
    the gesture shown). ``units``: ``cm`` or ``m`` (positions are converted to cm).
    """
    path = Path(path)
    scale = {"cm": 1.0, "m": 100.0}.get(units)
    if scale is None:
        raise RecordingError(f"{path}: units must be 'cm' or 'm', got {units!r}")
    try:
        text = read_text(path, error=RecordingError, what="CSV")
    except OSError as exc:
        raise RecordingError(f"{path}: cannot read ({exc})") from None
    reader = csv.DictReader(io.StringIO(text))
    cols = reader.fieldnames or []
    missing = [c for c in ("t", *CSV_POSE_COLUMNS, "label") if c not in cols]
    if missing:
        raise RecordingError(f"{path}: line 1: missing column(s) {', '.join(missing)}")
    has_button, has_prog = "button" in cols, "progress" in cols
    ts, pose, labels, button, prog, lines = [], [], [], [], [], []
    for row in reader:
        line = reader.line_num
        if None in row or None in row.values():  # csv puts extra cells under None, missing ones as None
            n = len(row) - 1 + len(row[None]) if None in row else sum(v is not None for v in row.values())
            raise RecordingError(f"{path}: line {line}: {n} cells, the header has {len(cols)} (truncated or misaligned row)")
        lines.append(line)
        try:
            ts.append(float(row["t"]))
            pose.append([float(row[c]) if row[c] not in ("", None) else np.nan for c in CSV_POSE_COLUMNS])
        except (TypeError, ValueError):
            bad = next(c for c in ("t", *CSV_POSE_COLUMNS) if not _is_float(row.get(c)))
            raise RecordingError(f"{path}: line {line}: column {bad!r} is not a number: {row.get(bad)!r}") from None
        try:
            labels.append(LABELS.index(parse_direction(row["label"] or "none")))
        except ValueError as exc:
            raise RecordingError(f"{path}: line {line}: column 'label': {exc}") from None
        if has_button:
            if row["button"] not in ("0", "1"):
                raise RecordingError(f"{path}: line {line}: column 'button' must be 0 or 1, got {row['button']!r}")
            button.append(row["button"] == "1")
        if has_prog:
            try:
                q = float(row["progress"] or 0.0)
            except ValueError:
                raise RecordingError(f"{path}: line {line}: column 'progress' is not a number") from None
            if not 0.0 <= q <= 1.0:
                raise RecordingError(f"{path}: line {line}: column 'progress' must be in [0, 1], got {q}")
            prog.append(q)
    if len(ts) < 2:
        raise RecordingError(f"{path}: needs at least two data rows, got {len(ts)}")
    t = np.asarray(ts)
    if not np.isfinite(t).all():
        i = int(np.flatnonzero(~np.isfinite(t))[0])
        raise RecordingError(f"{path}: line {lines[i]}: column 't' must be a finite number, got {t[i]}")
    dt = np.diff(t)
    if np.any(dt <= 0):
        i = int(np.flatnonzero(dt <= 0)[0])
        raise RecordingError(f"{path}: line {lines[i + 1]}: column 't' must increase ({t[i]} then {t[i + 1]})")
    step = float(np.median(dt))
    if np.any(np.abs(dt - step) > 0.1 * step):
        i = int(np.flatnonzero(np.abs(dt - step) > 0.1 * step)[0])
        k = dt[i] / step
        hint = (f"about {round(k) - 1} missing frame(s) here: add that many rows with empty pose cells"
                if k > 1.5 and abs(k - round(k)) < 0.1 else "resample the recording to a fixed rate first")
        raise RecordingError(f"{path}: line {lines[i + 1]}: uneven time step ({dt[i]:.5f} s, median {step:.5f} s, "
                             f"within 10 % wanted); {hint}")
    rate = float(fps) if fps is not None else 1.0 / step
    if fps is None and abs(rate - round(rate)) < 1e-3 * rate:
        rate = float(round(rate))  # 90 Hz, not 90.00000000004 from the timestamps' rounding
    p = np.asarray(pose).reshape(len(t), 3, 7)
    lab = np.asarray(labels, dtype=np.int64)
    if has_button:
        run, q = progress_from_button(np.asarray(button))
        lab = np.where(run >= 0, lab, NONE)
        q = np.where(lab == NONE, 0.0, q)
    elif has_prog:
        q = np.where(lab == NONE, 0.0, np.asarray(prog))
    else:
        q = ramps(lab)
    rot = p[..., 3:]
    n = np.linalg.norm(rot, axis=-1, keepdims=True)
    ok = np.isfinite(p).all(-1) & (np.abs(n[..., 0] - 1.0) < 0.05)  # renormalise small drift, drop junk
    with np.errstate(invalid="ignore"):      # inf / inf in a junk cell: dropped below, not a numpy warning
        rot = np.where(ok[..., None], rot / np.where(n > 0, n, 1.0), np.nan)
    try:
        rec = Recording(p[..., :3] * scale, rot, lab, q, fps=rate, valid=ok, name=path.stem,
                        meta={"source": str(path), "units": units})
    except RecordingError as exc:
        raise RecordingError(f"{path}: {exc}") from None
    return _tracked(rec, path)


def _is_float(s) -> bool:
    try:
        float(s)
        return True
    except (TypeError, ValueError):
        return False
