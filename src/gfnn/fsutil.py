"""Atomic, durable file writes used everywhere gfnn writes results, models or checkpoints,
and the one UTF-8 text (and CSV) reader the user-facing loaders share.

A write goes to a temporary file in the destination folder, is flushed and fsync'ed, then
renamed over the destination with :func:`os.replace`, so a reader (or a crash) sees either
the old file or the new one, never a torn one. Permissions follow the umask (``mkstemp``
alone would make files 0600). Pure standard library: importable by the numpy runtime.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import json
import math
import os
import tempfile
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import TypeVar

T = TypeVar("T")

_UMASK = os.umask(0o022)
os.umask(_UMASK)


def _fsync_dir(folder: Path) -> None:
    try:  # make the rename itself durable; not possible on every platform
        dfd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:  # pragma: no cover
        pass


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = ".tmp") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` atomically.

    For writers that want a file name (``fig.savefig(tmp)``, ``np.savez(tmp)``). Keep the
    real extension in ``suffix`` when the writer infers the format from it.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.close(fd)
    try:
        os.chmod(tmp, 0o666 & ~_UMASK)
        yield Path(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically and durably."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """UTF-8 text version of :func:`atomic_write_bytes`."""
    atomic_write_bytes(path, text.encode("utf-8"))


def read_text(path: str | os.PathLike, error: Callable[[str], Exception] = ValueError,
              what: str = "file") -> str:
    """The text of a user's UTF-8 file, with an editor's or spreadsheet's byte order mark dropped.

    A file that is not UTF-8 raises ``error(message)``, the message naming the file and the first
    bad byte (``"x.csv: not UTF-8 text (byte 12); save the CSV as UTF-8"``), so each loader raises
    its own error type. Other ``OSError`` s (missing file, permissions) pass through unchanged.
    """
    try:
        return Path(path).read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not UTF-8 text (byte {exc.start}); save the {what} as UTF-8") from None


def read_csv_rows(path: str | os.PathLike, columns: Sequence[str], error: Callable[[str], Exception] = ValueError,
                  hint: str = "") -> list[tuple[int, dict]]:
    """The rows of a user's CSV file with a header row, as ``(line number, {column: cell})``
    (:func:`read_text`: UTF-8, byte order mark dropped). A file that cannot be read, or whose
    header lacks one of ``columns``, raises ``error(message)`` naming the file (and line 1 and
    the columns wanted; ``hint`` is added to that message)."""
    try:
        reader = csv.DictReader(read_text(path, error=error, what="CSV").splitlines())
        rows = [(reader.line_num, r) for r in reader]
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc})") from None
    if not set(columns) <= set(reader.fieldnames or ()):
        got = ",".join(reader.fieldnames or ())
        raise error(f"{path}: line 1: the header must name the columns {','.join(columns)} (got {got[:60]!r})"
                    + (f"; {hint}" if hint else ""))
    for line, r in rows:     # cells past the header's columns (a shifted row); empty ones are a trailing comma
        extra = [c for c in (r.get(None) or []) if c.strip()]
        if extra:
            raise error(f"{path}: line {line}: {len(extra)} cell(s) more than the header's {len(reader.fieldnames)} "
                        f"columns ({extra[0][:40]!r}); is a comma missing or one too many?")
    return rows


def read_npz(path: str | os.PathLike, error: Callable[[str], Exception] = ValueError,
             what: str = ".npz file") -> dict:
    """Every array of a user's ``.npz`` (``allow_pickle=False``), read into memory.

    A file that is not a zip archive (numpy would then try it as a pickle and suggest
    ``allow_pickle=True``), a damaged archive, or a field holding Python objects raises
    ``error(message)`` naming the file; a missing file raises ``FileNotFoundError``.
    """
    import zipfile

    import numpy as np

    path = Path(path)
    with open(path, "rb") as f:           # FileNotFoundError / PermissionError pass through
        magic = f.read(4)
    if magic not in (b"PK\x03\x04", b"PK\x05\x06"):
        raise error(f"{path}: not a readable {what} (not a zip archive of arrays: it starts with {magic!r})")
    out, objects = {}, None
    try:
        with np.load(path, allow_pickle=False) as z:
            for k in z.files:
                try:
                    out[k] = z[k]
                except ValueError as exc:
                    if "pickle" not in str(exc):
                        raise
                    objects = k
                    break
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise error(f"{path}: not a readable {what} ({str(exc)[:160]})") from None
    if objects is not None:
        raise error(f"{path}: field {objects!r} holds Python objects; a {what} of plain arrays "
                    "(numbers, strings, booleans) is expected")
    return out


def json_clean(x):
    """Make ``x`` strict JSON: numpy scalars/arrays to Python, NaN/Inf to None, keys to str."""
    if hasattr(x, "tolist") and type(x).__module__ == "numpy":  # numpy scalar or array
        x = x.tolist()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {str(k): json_clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_clean(v) for v in x]
    return x


def canonical_json(x) -> str:
    """Canonical JSON of a config: dataclasses as dicts, numpy scalars as Python numbers,
    sorted keys, no spaces; a non-finite float becomes its string. Hash this for identities
    (e.g. the procedural generators' ``config_hash``)."""
    return json.dumps(_jsonable(x), sort_keys=True, separators=(",", ":"))


def _jsonable(x):
    import dataclasses

    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {k: _jsonable(v) for k, v in dataclasses.asdict(x).items()}
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if type(x).__module__ == "numpy" and hasattr(x, "item"):
        x = x.item()
    if isinstance(x, float):
        return float(repr(x)) if math.isfinite(x) else str(x)
    return x


def write_json(path: str | os.PathLike, obj, indent: int | None = 1) -> Path:
    """Atomically write ``obj`` (cleaned by :func:`json_clean`) as JSON; returns the path."""
    atomic_write_text(path, json.dumps(json_clean(obj), indent=indent) + "\n")
    return Path(path)


def save_figure(fig, path: str | os.PathLike, close: bool = True, **savefig_kw) -> Path:
    """Atomically save a matplotlib figure (format from the suffix); close it by default."""
    path = Path(path)
    try:
        with atomic_path(path, suffix=path.suffix or ".png") as tmp:
            fig.savefig(tmp, **savefig_kw)
    finally:
        if close:
            import matplotlib.pyplot as plt

            plt.close(fig)
    return path


def versions_key(files: Iterable[str | os.PathLike], *extra: str) -> str:
    """A key that changes when any of ``files`` changes version (appears, vanishes, or changes
    size or modification time) or any of ``extra`` (e.g. a record's content, a code version)
    changes: what :func:`cached_json` compares."""
    h = hashlib.sha256()
    for f in files:
        f = Path(f)
        st = f.stat() if f.is_file() else None
        h.update(f"{f.name}:{st.st_size}:{st.st_mtime_ns};".encode() if st else f"{f.name}:-;".encode())
    for e in extra:
        h.update(b"\0" + str(e).encode())
    return h.hexdigest()


def cached_json(cache: str | os.PathLike, key: str, compute: Callable[[], T]) -> T:
    """``compute()``, kept in the JSON file ``cache`` under ``key`` and reused while the key is
    the same (see :func:`versions_key`). A damaged or stale cache is recomputed; a None result
    is not kept (nor anything when ``cache`` cannot be written). The value is returned as JSON
    gives it back (:func:`json_clean`), the first time as every later time."""
    cache = Path(cache)
    if cache.is_file():
        try:
            c = json.loads(cache.read_text())
            if c.get("key") == key:
                return c["value"]
        except (OSError, json.JSONDecodeError, KeyError, AttributeError):
            pass  # recomputed below
    v = compute()
    if v is None:
        return v
    try:
        write_json(cache, {"key": key, "value": v})
    except OSError:  # a read-only run folder: the value still counts, it is just not kept
        pass
    return json.loads(json.dumps(json_clean(v)))
