"""Atomic writes keep the old file on failure; strict JSON cleaning."""

import json
import math
import os

import numpy as np
import pytest

from gfnn.fsutil import (atomic_path, atomic_write_text, cached_json, json_clean, read_text, versions_key,
                         write_json)


def test_atomic_write_replaces_and_keeps_permissions(tmp_path):
    p = tmp_path / "sub" / "a.txt"
    atomic_write_text(p, "one")
    atomic_write_text(p, "two")
    assert p.read_text() == "two"
    assert (os.stat(p).st_mode & 0o777) == 0o666 & ~_umask()
    assert [f.name for f in p.parent.iterdir()] == ["a.txt"]  # no temporary left


def test_failed_write_leaves_old_file(tmp_path):
    p = tmp_path / "a.txt"
    atomic_write_text(p, "old")
    with pytest.raises(RuntimeError):
        with atomic_path(p) as tmp:
            tmp.write_text("half")
            raise RuntimeError("crash mid-write")
    assert p.read_text() == "old"
    assert [f.name for f in tmp_path.iterdir()] == ["a.txt"]


def test_json_clean_and_write(tmp_path):
    obj = {1: np.float32(1.5), "a": np.arange(3), "n": float("nan"), "t": (np.int64(2), math.inf)}
    assert json_clean(obj) == {"1": 1.5, "a": [0, 1, 2], "n": None, "t": [2, None]}
    p = write_json(tmp_path / "x.json", obj)
    assert json.loads(p.read_text())["a"] == [0, 1, 2]


def test_cached_json_reuses_until_the_key_changes(tmp_path):
    """The value is computed once per key; a changed input file version, a changed extra, a
    damaged cache file all recompute; a None result is not kept; the first answer equals the
    later ones (both as JSON gives them back)."""
    calls = []

    def compute(v):
        def f():
            calls.append(v)
            return v
        return f

    data, cache = tmp_path / "data.bin", tmp_path / "c.json"
    data.write_bytes(b"1")
    k = versions_key([data, tmp_path / "absent"], "x")
    assert cached_json(cache, k, compute({"a": (1, float("nan"))})) == {"a": [1, None]}
    assert cached_json(cache, k, compute("other")) == {"a": [1, None]} and len(calls) == 1
    assert versions_key([data, tmp_path / "absent"], "y") != k                   # extra counts
    os.utime(data, ns=(1, 1))
    k2 = versions_key([data, tmp_path / "absent"], "x")
    assert k2 != k and cached_json(cache, k2, compute(2)) == 2 and len(calls) == 2
    (tmp_path / "absent").write_bytes(b"")                                        # a file appearing counts
    assert versions_key([data, tmp_path / "absent"], "x") != k2
    cache.write_text("{not json")
    assert cached_json(cache, k2, compute(3)) == 3 and len(calls) == 3
    none = tmp_path / "none.json"
    assert cached_json(none, k2, compute(None)) is None and not none.exists()


def _umask():
    m = os.umask(0)
    os.umask(m)
    return m


def test_read_text_drops_bom_and_names_non_utf8_file(tmp_path):
    """The shared loader read: a BOM is not content; a latin-1 file is the caller's error type."""

    class LoaderError(ValueError):
        pass

    p = tmp_path / "take.csv"
    p.write_bytes("\ufefft,label\n0,Up\n".encode("utf-8"))
    assert read_text(p) == "t,label\n0,Up\n"
    p.write_bytes(b"t,label\n0,caf\xe9\n")
    with pytest.raises(LoaderError, match=r"take\.csv: not UTF-8 text \(byte 13\); save the CSV as UTF-8"):
        read_text(p, error=LoaderError, what="CSV")
    with pytest.raises(FileNotFoundError):  # other OS errors are not disguised as encoding errors
        read_text(tmp_path / "missing.csv", error=LoaderError)


def test_read_npz_names_the_file_for_what_numpy_would_misreport(tmp_path):
    """numpy reads a non-zip '.npz' as a pickle and suggests allow_pickle=True; the loaders'
    shared reader says what the file is not, and refuses object fields without unpickling."""
    from gfnn.fsutil import read_npz

    class TakeError(ValueError):
        pass

    np.savez(tmp_path / "ok.npz", x=np.arange(3), s=np.array("name"))
    d = read_npz(tmp_path / "ok.npz", TakeError, "take")
    assert set(d) == {"x", "s"} and d["x"].tolist() == [0, 1, 2] and str(d["s"]) == "name"
    (tmp_path / "text.npz").write_text("positions,1,2\n")
    with pytest.raises(TakeError, match=r"text\.npz: not a readable take \(not a zip archive of arrays: it starts "
                                        r"with b'posi'\)") as ei:
        read_npz(tmp_path / "text.npz", TakeError, "take")
    assert "allow_pickle" not in str(ei.value)
    (tmp_path / "empty.npz").write_bytes(b"")
    with pytest.raises(TakeError, match=r"empty\.npz: not a readable take"):
        read_npz(tmp_path / "empty.npz", TakeError, "take")
    (tmp_path / "cut.npz").write_bytes((tmp_path / "ok.npz").read_bytes()[:40])
    with pytest.raises(TakeError, match=r"cut\.npz: not a readable take \("):
        read_npz(tmp_path / "cut.npz", TakeError, "take")
    np.savez(tmp_path / "obj.npz", a=np.zeros(2), o=np.array([{"x": 1}], dtype=object))
    with pytest.raises(TakeError, match=r"obj\.npz: field 'o' holds Python objects"):
        read_npz(tmp_path / "obj.npz", TakeError, "take")
    with pytest.raises(FileNotFoundError):
        read_npz(tmp_path / "missing.npz", TakeError, "take")


def test_read_csv_rows_refuses_cells_past_the_header(tmp_path):
    """A shifted row (a comma too many) was read with its extra cells dropped; a trailing
    comma (an empty extra cell, as spreadsheets write) is still fine."""
    from gfnn.fsutil import read_csv_rows

    p = tmp_path / "s.csv"
    p.write_text("start_s,end_s,label\n0.5,1.0,Up,\n1.5,2.0,Left\n")
    assert [r["label"] for _, r in read_csv_rows(p, ("start_s", "end_s", "label"))] == ["Up", "Left"]
    p.write_text("start_s,end_s,label\n0.5,1.0,Up\n1.5,2,0,Left\n")
    with pytest.raises(ValueError, match=r"s\.csv: line 3: 1 cell\(s\) more than the header's 3 columns \('Left'\)"):
        read_csv_rows(p, ("start_s", "end_s", "label"))
