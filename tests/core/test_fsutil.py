"""Atomic writes keep the old file on failure; strict JSON cleaning."""

import json
import math
import os

import numpy as np
import pytest

from gfnn.fsutil import atomic_path, atomic_write_text, json_clean, write_json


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


def _umask():
    m = os.umask(0)
    os.umask(m)
    return m
