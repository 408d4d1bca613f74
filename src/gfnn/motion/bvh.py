"""BVH (Biovision hierarchy) reader and writer.

The thesis's quadruped data (§4.2) and most motion-capture libraries come as BVH. The
reader accepts:

* any number of channels per joint from ``X/Y/Zposition`` and ``X/Y/Zrotation`` (0 to 6,
  in any order; position channels on non-root joints too, as in the Bandai Namco set);
* a rotation order per joint (the order of its rotation channels, intrinsic: channels
  ``Zrotation Xrotation Yrotation`` mean ``R = Rz @ Rx @ Ry``);
* ``End Site`` blocks (kept in :attr:`Skeleton.end_sites`), LF, CRLF or CR line endings,
  tabs, blank lines, braces on their own line or at the end of a ``JOINT`` line.

Position channels *replace* the joint's OFFSET for that frame (the usual reading); joints
without them use the OFFSET. Units and axes are the file's own: ``load_bvh`` converts
nothing (``Motion.global_positions()`` is in the file's units); the dataset loaders
(:mod:`gfnn.motion.dataset`) convert to the internal convention.

Every problem raises :class:`BVHError` (a ``ValueError``) naming the file, the line and
the problem. Allocation is bounded: the declared ``Frames`` count must match the data lines
actually present before any frame array is allocated, and the numbers of joints, channels,
frames and bytes are capped (module constants below).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from gfnn.motion import quat as Q
from gfnn.motion.skeleton import FPS_RANGE, Motion, Skeleton

__all__ = ["BVHError", "load_bvh", "loads_bvh", "save_bvh", "dumps_bvh"]

MAX_JOINTS = 4096
MAX_FRAMES = 2_000_000
MAX_BYTES = 1 << 30  # 1 GiB of text
MAX_DEPTH = 512
MAX_ABS_VALUE = 1e12  # larger offsets, positions or angles are corruption, not data
MIN_FRAME_TIME, MAX_FRAME_TIME = 1.0 / FPS_RANGE[1], 1.0 / FPS_RANGE[0]   # 10 kHz to 1 Hz

_CHANNELS = {
    "xposition": ("p", 0), "yposition": ("p", 1), "zposition": ("p", 2),
    "xrotation": ("r", 0), "yrotation": ("r", 1), "zrotation": ("r", 2),
}
_CH_NAMES = {("p", 0): "Xposition", ("p", 1): "Yposition", ("p", 2): "Zposition",
             ("r", 0): "Xrotation", ("r", 1): "Yrotation", ("r", 2): "Zrotation"}


class BVHError(ValueError):
    """A malformed BVH file; the message names the file, the line and the problem."""

    def __init__(self, problem: str, line: int | None = None, source: str = "<string>"):
        self.problem = problem
        self.line = line
        self.source = source
        where = f"{source}, line {line}" if line is not None else source
        super().__init__(f"{where}: {problem}")


class _Tokens:
    """Tokens with their line numbers, from the hierarchy part of the file."""

    def __init__(self, lines: list[str], source: str):
        self.lines = lines
        self.source = source
        self.i = 0  # current line index
        self.toks: list[str] = []
        self.k = 0

    def err(self, problem: str, line: int | None = None) -> BVHError:
        return BVHError(problem, self.lineno if line is None else line, self.source)

    @property
    def lineno(self) -> int:
        return min(self.i, len(self.lines)) if self.i else 1

    def _fill(self) -> bool:
        while self.k >= len(self.toks):
            if self.i >= len(self.lines):
                return False
            self.toks = self.lines[self.i].split()
            self.k = 0
            self.i += 1
        return True

    def peek(self) -> str | None:
        return self.toks[self.k] if self._fill() else None

    def next(self, what: str) -> str:
        if not self._fill():
            raise BVHError(f"unexpected end of file, expected {what}", max(len(self.lines), 1),
                           self.source)
        t = self.toks[self.k]
        self.k += 1
        return t

    def rest_of_line(self) -> list[str]:
        """Remaining tokens of the current line (consumed)."""
        out = self.toks[self.k:]
        self.k = len(self.toks)
        return out

    def expect(self, word: str) -> None:
        t = self.next(repr(word))
        if t != word:
            raise self.err(f"expected {word!r}, found {t!r}")

    def number(self, what: str) -> float:
        t = self.next(what)
        try:
            v = float(t)
        except ValueError:
            raise self.err(f"{what}: {t!r} is not a number") from None
        if not math.isfinite(v):
            raise self.err(f"{what}: {t!r} is not finite")
        if abs(v) > MAX_ABS_VALUE:
            raise self.err(f"{what}: {t!r} is out of range (|x| > {MAX_ABS_VALUE:g})")
        return v


def _parse_hierarchy(tk: _Tokens):
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[list[tuple[str, int]]] = []
    end_sites: dict[int, np.ndarray] = {}

    t = tk.next("HIERARCHY")
    if t.upper() != "HIERARCHY":
        raise tk.err(f"expected 'HIERARCHY', found {t!r}")
    t = tk.next("ROOT")
    if t.upper() != "ROOT":
        raise tk.err(f"expected 'ROOT', found {t!r}")

    stack: list[int] = []  # joint index of each open '{' (-2 for an End Site block)
    kind = "ROOT"
    while True:
        # ----- a joint header: name, '{', OFFSET, CHANNELS
        line = tk.lineno
        rest = tk.rest_of_line()
        brace_on_line = bool(rest) and rest[-1] == "{"
        if brace_on_line:
            rest = rest[:-1]
        if not rest:
            raise tk.err(f"{kind} without a name", line)
        name = " ".join(rest)
        if name in names:
            raise tk.err(f"duplicate joint name {name!r}", line)
        if len(names) >= MAX_JOINTS:
            raise tk.err(f"more than {MAX_JOINTS} joints", line)
        if len(stack) >= MAX_DEPTH:
            raise tk.err(f"hierarchy deeper than {MAX_DEPTH}", line)
        if not brace_on_line:
            tk.expect("{")
        j = len(names)
        names.append(name)
        parents.append(stack[-1] if stack else -1)
        stack.append(j)
        tk.expect("OFFSET")
        offsets.append([tk.number(f"OFFSET of {name!r}") for _ in range(3)])
        if tk.peek() == "CHANNELS":
            tk.next("CHANNELS")
            cline = tk.lineno
            cnt_tok = tk.next("channel count")
            try:
                cnt = int(cnt_tok)
            except ValueError:
                raise tk.err(f"channel count {cnt_tok!r} of {name!r} is not an integer") from None
            if not 0 <= cnt <= 6:
                raise tk.err(f"joint {name!r} declares {cnt} channels (0 to 6 allowed)", cline)
            chans = []
            for _ in range(cnt):
                c = tk.next(f"a channel name of {name!r}")
                key = _CHANNELS.get(c.lower())
                if key is None:
                    raise tk.err(f"unknown channel {c!r} on {name!r} (CHANNELS on line "
                                 f"{cline} declares {cnt}; wrong count?)")
                if key in chans:
                    raise tk.err(f"channel {c!r} repeated on {name!r}")
                chans.append(key)
            channels.append(chans)
        else:
            channels.append([])
        # ----- children, end sites, closing braces
        while True:
            t = tk.next("JOINT, End Site, '}' or MOTION")
            if t == "JOINT":
                kind = "JOINT"
                break
            if t == "End":
                line = tk.lineno
                site = tk.rest_of_line()
                if site and site[-1] == "{":
                    site = site[:-1]
                    opened = True
                else:
                    opened = False
                if site != ["Site"]:
                    raise tk.err(f"expected 'End Site', found 'End {' '.join(site)}'", line)
                if not opened:
                    tk.expect("{")
                tk.expect("OFFSET")
                off = [tk.number("End Site OFFSET") for _ in range(3)]
                tk.expect("}")
                if not stack:
                    raise tk.err("End Site outside any joint")
                owner = stack[-1]
                if owner in end_sites:
                    raise tk.err(f"joint {names[owner]!r} has more than one End Site")
                end_sites[owner] = np.asarray(off)
                continue
            if t == "}":
                if not stack:
                    raise tk.err("unbalanced '}'")
                stack.pop()
                continue
            if t.upper() == "MOTION":
                if stack:
                    raise tk.err(f"MOTION before the hierarchy is closed ({len(stack)} "
                                 "unclosed '{')")
                return names, parents, offsets, channels, end_sites
            if t.upper() == "ROOT":
                raise tk.err("more than one ROOT is not supported")
            if t.lower() in _CHANNELS and channels and channels[-1] is not None:
                raise tk.err(f"unexpected {t!r} in the hierarchy: a channel name after {names[-1]!r}'s "
                             f"{len(channels[-1])} declared channels (CHANNELS count too small?)")
            raise tk.err(f"unexpected {t!r} in the hierarchy")
        if not stack:
            raise tk.err("JOINT after the root was closed")


def _header_value(tk: _Tokens, label: str) -> str:
    """Value after ``label`` (e.g. 'Frames:' or 'Frame Time:'), robust to spacing."""
    words = label.split()
    first = tk.next(label)
    toks = [first]
    if len(words) == 2:
        toks.append(tk.next(label))
    joined = " ".join(toks)
    if joined == label:
        return tk.next(f"the value of {label}")
    if len(words) == 1 and first.startswith(label) and len(first) > len(label):
        return first[len(label):]
    if len(words) == 2 and toks[0] == words[0] and toks[1].startswith(words[1]) \
            and len(toks[1]) > len(words[1]):
        return toks[1][len(words[1]):]
    raise tk.err(f"expected {label!r}, found {joined!r}")


def loads_bvh(text: str, source: str = "<string>", name: str = "") -> Motion:
    """Parse BVH text (see :func:`load_bvh`)."""
    if len(text) > MAX_BYTES:
        raise BVHError(f"file larger than {MAX_BYTES} bytes", None, source)
    lines = text.removeprefix("\ufeff").splitlines()  # a UTF-8 byte order mark is not content
    tk = _Tokens(lines, source)
    names, parents, offsets, channels, end_sites = _parse_hierarchy(tk)

    fline = tk.lineno
    ftok = _header_value(tk, "Frames:")
    try:
        n_frames = int(ftok)
    except ValueError:
        raise tk.err(f"Frames: {ftok!r} is not an integer", fline) from None
    if n_frames < 0:
        raise tk.err(f"Frames: negative count {n_frames}", fline)
    if n_frames > MAX_FRAMES:
        raise tk.err(f"Frames: {n_frames} exceeds the limit of {MAX_FRAMES}", fline)
    tline = tk.lineno
    ttok = _header_value(tk, "Frame Time:")
    try:
        frame_time = float(ttok)
    except ValueError:
        raise tk.err(f"Frame Time: {ttok!r} is not a number", tline) from None
    if not (math.isfinite(frame_time) and frame_time > 0):
        raise tk.err(f"Frame Time: must be a positive number, got {ttok!r}", tline)
    if not MIN_FRAME_TIME <= frame_time <= MAX_FRAME_TIME:
        raise tk.err(f"Frame Time: {ttok!r} is outside [{MIN_FRAME_TIME:g}, "
                     f"{MAX_FRAME_TIME:g}] seconds", tline)
    if tk.k < len(tk.toks):
        raise tk.err(f"unexpected {tk.toks[tk.k]!r} after Frame Time")

    n_ch = sum(len(c) for c in channels)
    data_idx = [i for i in range(tk.i, len(lines)) if lines[i].strip()]
    if len(data_idx) != n_frames:
        last = data_idx[-1] + 1 if data_idx else len(lines)
        what = "truncated file" if len(data_idx) < n_frames else "extra data"
        raise BVHError(f"{what}: Frames declares {n_frames} frames but {len(data_idx)} "
                       "data lines follow", last if data_idx else tline, source)
    if n_frames * max(n_ch, 1) > 64 * MAX_FRAMES:
        raise BVHError(f"{n_frames} frames x {n_ch} channels is too large", fline, source)
    rows = []
    for i in data_idx:
        toks = lines[i].split()
        if len(toks) != n_ch:
            raise BVHError(f"frame line has {len(toks)} values, expected {n_ch} "
                           f"(the channel count of the hierarchy)", i + 1, source)
        rows.append(toks)
    if n_ch:
        try:
            data = np.array(rows, dtype=np.float64).reshape(n_frames, n_ch)
        except ValueError:
            for i, toks in zip(data_idx, rows):
                for c, t in enumerate(toks):
                    try:
                        float(t)
                    except ValueError:
                        raise BVHError(f"value {c + 1} ({t!r}) is not a number", i + 1,
                                       source) from None
            raise BVHError("could not parse the frame data", data_idx[0] + 1, source) from None
        bad = ~np.isfinite(data)
        if bad.any():
            r, c = np.argwhere(bad)[0]
            raise BVHError(f"value {c + 1} ({rows[r][c]!r}) is not finite", data_idx[r] + 1,
                           source)
        big = np.abs(data) > MAX_ABS_VALUE
        if big.any():
            r, c = np.argwhere(big)[0]
            raise BVHError(f"value {c + 1} ({rows[r][c]!r}) is out of range "
                           f"(|x| > {MAX_ABS_VALUE:g})", data_idx[r] + 1, source)
    else:
        data = np.zeros((n_frames, 0))

    skel = Skeleton(names, np.asarray(parents), np.asarray(offsets), end_sites)
    J = len(names)
    rot = Q.identity((n_frames, J))
    pos = np.broadcast_to(skel.offsets, (n_frames, J, 3)).copy()
    col = 0
    for j, chans in enumerate(channels):
        q = None
        for kind, axis in chans:
            v = data[:, col]
            col += 1
            if kind == "p":
                pos[:, j, axis] = v
            else:
                b = np.zeros((n_frames, 4))
                half = np.deg2rad(v) * 0.5
                b[:, axis] = np.sin(half)
                b[:, 3] = np.cos(half)
                q = b if q is None else Q.qmul(q, b)
        if q is not None:
            rot[:, j] = q
    fps = 1.0 / frame_time
    if abs(fps - round(fps)) < 1e-5 * fps:  # "0.0333333" means 30 fps
        fps = float(round(fps))
    return Motion(skel, fps, rot, pos, name)


def load_bvh(path: str | os.PathLike) -> Motion:
    """Read a BVH file into a :class:`Motion` (file's units and axes; ``name`` = file stem).

    Raises :class:`BVHError` naming the file and line for any malformed content.
    """
    path = Path(path)
    size = path.stat().st_size
    if size > MAX_BYTES:
        raise BVHError(f"file larger than {MAX_BYTES} bytes", None, str(path))
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    return loads_bvh(text, str(path), path.stem)


def _fmt(x: np.ndarray, precision: int) -> np.ndarray:
    return np.char.mod(f"%.{precision}f", x)


def dumps_bvh(motion: Motion, order: str = "ZYX", precision: int = 6,
              positions: str = "auto") -> str:
    """BVH text of ``motion`` (see :func:`save_bvh`)."""
    order = order.upper()
    if sorted(order) != ["X", "Y", "Z"]:
        raise ValueError(f"save_bvh: order must be a permutation of XYZ, got {order!r}")
    if positions not in ("auto", "root", "all"):
        raise ValueError(f"save_bvh: positions must be 'auto', 'root' or 'all', got {positions!r}")
    sk = motion.skeleton
    for n in sk.names:
        if not n.strip() or any(c in n for c in "{}\r\n") or n != n.strip():
            raise ValueError(f"save_bvh: joint name {n!r} cannot be written to BVH")
    J = len(sk)
    T = motion.num_frames
    tol = 0.5 * 10.0 ** (-precision)
    if positions == "all":
        has_pos = np.ones(J, bool)
    else:
        has_pos = np.zeros(J, bool)
        if positions == "auto" and T:
            dev = np.abs(motion.positions - sk.offsets[None]).max(axis=(0, 2))
            has_pos = dev > tol
    has_pos[0] = True
    rot_ch = " ".join(f"{a}rotation" for a in order)
    pos_ch = "Xposition Yposition Zposition"
    f = f"%.{precision}f"

    children = [[] for _ in range(J)]
    for j in range(1, J):
        children[sk.parents[j]].append(j)
    out: list[str] = ["HIERARCHY"]

    def emit(j: int, depth: int) -> None:
        ind = "  " * depth
        kw = "ROOT" if j == 0 else "JOINT"
        out.append(f"{ind}{kw} {sk.names[j]}")
        out.append(f"{ind}{{")
        o = sk.offsets[j]
        out.append(f"{ind}  OFFSET {f % o[0]} {f % o[1]} {f % o[2]}")
        if has_pos[j]:
            out.append(f"{ind}  CHANNELS 6 {pos_ch} {rot_ch}")
        else:
            out.append(f"{ind}  CHANNELS 3 {rot_ch}")
        for c in children[j]:
            emit(c, depth + 1)
        if j in sk.end_sites:
            e = sk.end_sites[j]
            out.append(f"{ind}  End Site")
            out.append(f"{ind}  {{")
            out.append(f"{ind}    OFFSET {f % e[0]} {f % e[1]} {f % e[2]}")
            out.append(f"{ind}  }}")
        out.append(f"{ind}}}")

    # iterative depth would be nicer, but J is capped and hierarchies are shallow
    import sys

    old = sys.getrecursionlimit()
    sys.setrecursionlimit(max(old, 4 * J + 100))
    try:
        emit(0, 0)
    finally:
        sys.setrecursionlimit(old)

    # channel columns in hierarchy (depth-first) order, which is how the reader reads them
    dfs: list[int] = []
    stack = [0]
    while stack:
        j = stack.pop()
        dfs.append(j)
        stack.extend(reversed(children[j]))
    eul = Q.q_to_euler(motion.rotations, order, degrees=True)  # (T, J, 3)
    cols = []
    for j in dfs:
        if has_pos[j]:
            cols.append(motion.positions[:, j])
        cols.append(eul[:, j])
    data = np.concatenate(cols, axis=1) if cols else np.zeros((T, 0))
    data = np.where(np.abs(data) < tol, 0.0, data)  # no "-0.000000"
    out.append("MOTION")
    out.append(f"Frames: {T}")
    out.append(f"Frame Time: {1.0 / motion.fps:.10f}")
    if T:
        txt = _fmt(data, precision)
        out.extend(" ".join(r) for r in txt)
    return "\n".join(out) + "\n"


def save_bvh(motion: Motion, path: str | os.PathLike, order: str = "ZYX",
             precision: int = 6, positions: str = "auto") -> Path:
    """Write ``motion`` as BVH (atomically: temp file + ``os.replace``).

    ``order``: intrinsic Euler order of every joint's rotation channels (``"ZYX"`` writes
    ``Zrotation Yrotation Xrotation``). ``positions``: which joints get position channels:
    ``"root"`` only the root, ``"all"`` every joint, ``"auto"`` (default) the root and any
    joint whose local translation differs from its offset in some frame. Values are written
    with ``precision`` decimals (angles in degrees). Joints are written in depth-first
    order; a skeleton whose joint order is not depth-first reads back with reordered
    joints.
    """
    from gfnn.fsutil import atomic_write_text

    path = Path(path)
    atomic_write_text(path, dumps_bvh(motion, order=order, precision=precision, positions=positions))
    return path
