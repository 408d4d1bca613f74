"""Data identity up to float rounding (gfnn.locomotion.fingerprint)."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gfnn.locomotion.fingerprint import (SKETCH_ATOL, array_sketch, compare, data_identity, identity_of_npz,
                                         rounding_classes)
from gfnn.locomotion.report import _data_sentence


def features(seed: int, n: int = 1500, c: int = 40) -> np.ndarray:
    """A feature-like float32 array: columns of very different scales and offsets, a constant
    column and an all-zero one, as the locomotion features have."""
    rng = np.random.default_rng(seed)
    scale = 10.0 ** rng.uniform(-2, 2.5, c)
    offset = rng.normal(0, 3, c) * scale
    a = (offset + scale * rng.standard_normal((n, c))).astype(np.float32)
    a[:, 3] = 1.0
    a[:, 7] = 0.0
    return a


def ulp_noise(a: np.ndarray, seed: int) -> np.ndarray:
    """Every value one float32 ulp up or down at random (exact zeros kept: computed zeros
    stay zero), the rounding another BLAS kernel can cause at most, everywhere at once."""
    rng = np.random.default_rng(seed)
    d = np.where(rng.random(a.shape) < 0.5, np.inf, -np.inf).astype(np.float32)
    return np.where(a == 0, a, np.nextafter(a, d))


def sketch_gap(a, b) -> float:
    return float(np.max(np.abs(np.subtract(array_sketch(a), array_sketch(b)))))


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000))
def test_one_ulp_everywhere_is_rounding(seed):
    a = features(seed)
    assert sketch_gap(a, ulp_noise(a, seed + 1)) < SKETCH_ATOL / 10


# derandomize: the sketch is a random projection, so how far one change moves it has a tail
# toward 0; fixed examples keep the suite deterministic (the 0.1 % case failed once in a run)
@settings(max_examples=15, deadline=None, derandomize=True)
@given(st.integers(0, 10_000), st.integers(0, 1499), st.integers(0, 39))
def test_real_changes_are_not_rounding(seed, row, col):
    a = features(seed)
    for what, b in [("one example scaled by 1%", _set(a, row, None, a[row] * np.float32(1.01))),
                    ("two examples swapped", _swap(a, row, (row + 1) % len(a))),
                    # 0.1 % of one column can fall under the tolerance (4 of 2 262 columns of these
                    # arrays; the sketch projects each column on 8 random directions): 1 % never did
                    ("one column rescaled by 1%", _set(a, None, col, a[:, col] * np.float32(1.01))),
                    ("one column shifted by 1% of its sd", _set(a, None, col, a[:, col] + np.float32(
                        0.01 * max(a[:, col].std(), 1e-3 * np.abs(a).mean()))))]:
        if col == 7 and what == "one column rescaled by 1%":
            continue  # the all-zero column rescaled is the same column
        assert sketch_gap(a, b) > 2 * SKETCH_ATOL, what


def _set(a, row, col, v):
    b = a.copy()
    if row is not None:
        b[row] = v
    else:
        b[:, col] = v
    return b


def _swap(a, i, j):
    b = a.copy()
    b[[i, j]] = a[[j, i]]
    return b


def test_sketch_is_deterministic_and_dtype_independent():
    a = features(3)
    assert array_sketch(a) == array_sketch(a.copy())
    assert array_sketch(a) == array_sketch(a.astype(np.float64))  # computed in float64 either way
    assert len(array_sketch(a)) == 32


@pytest.mark.parametrize("bad", [np.zeros(5), np.zeros((0, 3)), np.array([[1.0, np.nan]])])
def test_sketch_refuses_what_it_cannot_summarise(bad):
    with pytest.raises(ValueError, match="array_sketch"):
        array_sketch(bad)


def _npz(path, seed=0, perturb=False, frames=None):
    x = features(seed, 300, 21)
    y = features(seed + 1, 300, 35)
    xt, yt = features(seed + 2, 40, 21), features(seed + 3, 40, 35)
    if perturb:
        x, y, xt, yt = (ulp_noise(v, i) for i, v in enumerate((x, y, xt, yt)))
    fr = np.arange(300) if frames is None else frames
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, x_train=x, y_train=y, x_test=xt, y_test=yt, clip_train=np.zeros(300, np.int64),
             clip_test=np.zeros(40, np.int64), frame_train=fr, frame_test=np.arange(40),
             meta=np.array(json.dumps({"clips_train": ["a"], "clips_test": ["b"]})))
    return path


def test_identity_sha_is_the_bitwise_fingerprint(tmp_path):
    f = _npz(tmp_path / "data.npz")
    h = hashlib.sha256()
    with np.load(f) as z:
        for k in ("x_train", "y_train", "x_test", "y_test"):
            a = np.ascontiguousarray(z[k])
            h.update(k.encode() + str(a.dtype).encode() + str(a.shape).encode() + a.tobytes())
    assert identity_of_npz(f)["sha256"] == h.hexdigest()  # what the ledger's older records hold


def test_compare_reads_rounding_examples_and_missing_sketches(tmp_path):
    a = identity_of_npz(_npz(tmp_path / "a" / "data.npz"))
    b = identity_of_npz(_npz(tmp_path / "b" / "data.npz", perturb=True))
    other_frames = identity_of_npz(_npz(tmp_path / "c" / "data.npz", perturb=True,
                                        frames=np.arange(300)[::-1].copy()))
    other_values = identity_of_npz(_npz(tmp_path / "d" / "data.npz", seed=9))
    assert a["sha256"] != b["sha256"] and a["examples"] == b["examples"]
    assert compare(a, a) == "identical"
    assert compare(a, b) == compare(b, a) == "rounding"
    assert compare(a, other_frames) == "different"       # values up to rounding, other examples
    assert compare(a, other_values) == "different"       # same examples, other values
    assert compare(a, b["sha256"]) == "unknown"            # a record made before sketches
    assert compare(a["sha256"], a) == "identical"


def test_empty_split_and_missing_example_indices(tmp_path):
    f = _npz(tmp_path / "a" / "data.npz")
    z = dict(np.load(f))
    z["x_test"], z["y_test"] = z["x_test"][:0], z["y_test"][:0]        # a one-take folder: no test split
    z["clip_test"], z["frame_test"] = z["clip_test"][:0], z["frame_test"][:0]
    np.savez(tmp_path / "e.npz", **z)
    e = identity_of_npz(tmp_path / "e.npz")
    assert e["sketch"]["x_test"] == {"shape": [0, 21], "values": []}
    assert compare(e, e) == "identical" and compare(e, {**e, "sha256": "other"}) == "rounding"
    a = identity_of_npz(f)
    assert compare(a, e) == "different"                                # other examples
    assert compare({**a, "examples": None}, {**a, "sha256": "x", "examples": None}) == "unknown"


def test_rounding_classes_are_transitive_and_keep_unsketched_apart(tmp_path):
    a = identity_of_npz(_npz(tmp_path / "a" / "data.npz"))
    b = identity_of_npz(_npz(tmp_path / "b" / "data.npz", perturb=True))
    d = identity_of_npz(_npz(tmp_path / "d" / "data.npz", seed=9))
    idents = {"old": None, a["sha256"]: a, d["sha256"]: d, b["sha256"]: b}
    cls = rounding_classes(idents)
    assert [c["fingerprints"] for c in cls] == [["old"], [a["sha256"], b["sha256"]], [d["sha256"]]]
    assert [c["sketched"] for c in cls] == [False, True, True]


def test_data_identity_is_cached_beside_the_data(tmp_path):
    f = _npz(tmp_path / "run" / "data.npz")
    first = data_identity(f.parent)
    cache = f.parent / "data_identity.json"
    assert cache.is_file() and first == json.loads(json.dumps(identity_of_npz(f)))
    doctored = json.loads(cache.read_text())
    doctored["value"]["sha256"] = "cached"
    cache.write_text(json.dumps(doctored))
    assert data_identity(f.parent)["sha256"] == "cached"           # reused while the file stands
    _npz(f, seed=5)                                                  # a new version of the data
    assert data_identity(f.parent)["sha256"] == identity_of_npz(f)["sha256"] != "cached"
    assert data_identity(tmp_path / "none") is None


def test_results_sentence_on_the_runs_data():
    one = {"aaaa1111": ["gfnn_cubic_3x3/seed0", "mann8/seed0"]}
    assert "every run saw the same data" in _data_sentence(one, [])
    two = {"aaaa1111": ["mann8/seed0"], "bbbb2222": ["mann8/seed1"]}
    same = [{"fingerprints": ["aaaa1111", "bbbb2222"], "sketched": True}]
    apart = [{"fingerprints": ["aaaa1111"], "sketched": True}, {"fingerprints": ["bbbb2222"], "sketched": True}]
    blind = [{"fingerprints": ["aaaa1111"], "sketched": False}, {"fingerprints": ["bbbb2222"], "sketched": True}]
    assert "equal up to float rounding" in _data_sentence(two, same)
    assert "**the runs of this dataset did not all see the same data**" in _data_sentence(two, apart)
    s = _data_sentence(two, blind)
    assert "`aaaa1111` recorded before data sketches" in s and "cannot be read" in s
    assert "did not all see the same data" in _data_sentence(two, None)  # results made before classes
