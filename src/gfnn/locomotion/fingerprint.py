"""Data identity of a run: which examples it saw, and their values up to float rounding.

A sha256 over a run's ``data.npz`` arrays pins the data bit for bit, but the same data code on
the same takes gives other bits on another machine: OpenBLAS picks its kernels by CPU, and the
feature pipeline's float32 products round differently (measured on the dog data: builds with
``OPENBLAS_CORETYPE`` Haswell, Zen, Sandybridge and Prescott hash to two values, Haswell = Zen
and Sandybridge = Prescott, one float32 ulp apart; an earlier machine gave a third;
``benchmarks/locomotion_discussion.md``). So a run also gets

* ``examples``: sha256 over the clip names of each split and every example's clip and frame
  index, in order: exact, rounding cannot touch it; equal when two runs saw the same examples
  of the same takes in the same order;
* ``sketch``: per array a few scale-free numbers that move by ~1e-7 under rounding and by far
  more under any real change of the values (:func:`array_sketch`).

:func:`compare` reads two identities as ``"identical"`` (same sha256), ``"rounding"`` (same
examples, sketches within :data:`SKETCH_ATOL`), ``"different"`` or ``"unknown"`` (an identity
without a sketch, e.g. a run recorded before sketches existed, or without example indices).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

__all__ = ["ARRAYS", "SKETCH_ATOL", "SKETCH_VERSION", "array_sketch", "compare", "data_identity",
           "identity_of_npz", "rounding_classes"]

#: the float arrays of ``data.npz`` that the sha256 and the sketch cover
ARRAYS = ("x_train", "y_train", "x_test", "y_test")
#: bump when :func:`array_sketch` changes (part of the cache key)
SKETCH_VERSION = 1
#: largest sketch difference read as rounding. Measured on the dog data (5 689 x 210 / 351):
#: the BLAS-kernel builds differ by 1e-12; one float32 ulp up or down on every value moves the
#: sketch by <= 2.2e-7; even that plus an absolute noise of 3e-7 of the median column's magnitude
#: on every value (exact zeros included) by <= 1.6e-5. Real changes move it by more: one example
#: scaled by 1% >= 1.3e-4, one column scaled by 0.1% >= 6.4e-5, shifted by 1% of its sd >= 2.6e-4,
#: two examples swapped >= 3.5e-3. On other arrays a 0.1% rescale of one column can stay under
#: the tolerance (4 of 2 262 columns of the test's synthetic features: each column meets only 8
#: random directions); 1% moved it by >= 6e-5 on all of them (tests/locomotion/test_fingerprint.py)
SKETCH_ATOL = 2e-5
_K = 8  # random directions per sketch part


def array_sketch(a: np.ndarray) -> list[float]:
    """Summary of an (N, C) float array, 4 x 8 numbers, float64 throughout.

    Each column is centred on its mean and divided by its magnitude |mean| + sd, the scale its
    float rounding is relative to (floored at 1% of the median column's magnitude: rounding in a
    value that cancels to ~0 is relative to the terms that cancelled; an sd alone would blow up
    the rounding noise of a near-constant feature). 8 fixed random column directions, weighted
    by fixed random row weights (so the order of the examples counts), give the first 8
    numbers; the columns' mean and sd over that magnitude, and its log, along the same
    directions, the other 24. The random numbers depend only on N and C."""
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] < 1 or a.shape[1] < 1:
        raise ValueError(f"array_sketch needs a non-empty (N, C) array, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError("array_sketch: the array has non-finite values")
    n, c = a.shape
    mu = a.mean(0)
    sd = a.std(0)
    mag = np.abs(mu) + sd
    typical = float(np.median(mag)) or float(mag.max()) or 1.0
    scale = np.maximum(mag, 1e-2 * typical)
    w = np.random.default_rng([SKETCH_VERSION, c]).standard_normal((c, _K)) / np.sqrt(c)
    r = np.random.default_rng([SKETCH_VERSION, n, c]).standard_normal(n) / np.sqrt(n)
    rows = r @ (((a - mu) / scale) @ w)   # order- and content-sensitive, O(1)
    means = (mu / scale) @ w              # where each column sits, in (-1, 1)
    spreads = (sd / scale) @ w            # how far it spreads, in [0, 1]
    sizes = np.log(scale) @ w             # its units: a rescaled column moves only this part
    return [float(v) for v in np.concatenate([rows, means, spreads, sizes])]


def _examples_hash(z, meta: dict) -> str | None:
    keys = ("clip_train", "frame_train", "clip_test", "frame_test")
    if not all(k in z.files for k in keys):
        return None
    h = hashlib.sha256()
    for split in ("train", "test"):
        h.update(json.dumps(meta.get(f"clips_{split}")).encode())
    for k in keys:
        a = np.ascontiguousarray(z[k]).astype(np.int64)
        h.update(k.encode() + str(a.shape).encode() + a.tobytes())
    return h.hexdigest()


def identity_of_npz(f: str | os.PathLike) -> dict:
    """``{"sha256", "examples", "sketch": {array: {"shape", "values"}}}`` of a ``data.npz``;
    a file without the training and test arrays raises naming the file and the array."""
    f = Path(f)
    h = hashlib.sha256()
    sketch = {}
    with np.load(f, allow_pickle=False) as z:
        for k in ARRAYS:
            if k not in z.files:
                raise ValueError(f"{f}: no array {k!r} (has {', '.join(z.files)})")
            a = np.ascontiguousarray(z[k])
            h.update(k.encode() + str(a.dtype).encode() + str(a.shape).encode())
            h.update(a.tobytes())
            # an empty split (a one-take folder, test_fraction 0) has a shape and nothing to sketch
            vals = array_sketch(a) if a.size else []
            sketch[k] = {"shape": list(a.shape), "values": [float(f"{v:.12g}") for v in vals]}
        try:
            meta = json.loads(str(z["meta"])) if "meta" in z.files else {}
        except json.JSONDecodeError:
            meta = {}
        examples = _examples_hash(z, meta if isinstance(meta, dict) else {})
    return {"sha256": h.hexdigest(), "examples": examples, "sketch": sketch}


def data_identity(folder: str | os.PathLike) -> dict | None:
    """:func:`identity_of_npz` of ``<folder>/data.npz`` (None if absent), kept in
    ``<folder>/data_identity.json`` while the file's version and :data:`SKETCH_VERSION` stay."""
    from gfnn.fsutil import cached_json, versions_key

    f = Path(folder) / "data.npz"
    if not f.is_file():
        return None
    return cached_json(f.parent / "data_identity.json", versions_key([f], f"sketch{SKETCH_VERSION}"),
                       lambda: identity_of_npz(f))


def compare(a: dict | None, b: dict | None, atol: float = SKETCH_ATOL) -> str:
    """How two identities (:func:`identity_of_npz`, or a bare sha256 string for records made
    before sketches) relate: "identical" (the float arrays bit for bit, all that training
    reads), "rounding", "different" or "unknown"."""
    def norm(x):
        return {"sha256": x} if isinstance(x, str) else (x or {})

    a, b = norm(a), norm(b)
    if a.get("sha256") and a.get("sha256") == b.get("sha256"):
        return "identical"
    if not (a.get("sketch") and b.get("sketch")) or a.get("examples") is None or b.get("examples") is None:
        return "unknown"      # no sketch, or no example indices to tell the examples apart
    if a["examples"] != b["examples"]:
        return "different"
    sa, sb = a["sketch"], b["sketch"]
    if set(sa) != set(sb):
        return "different"
    for k in sa:
        if sa[k]["shape"] != sb[k]["shape"] or len(sa[k]["values"]) != len(sb[k]["values"]):
            return "different"
        if sa[k]["values"] and np.max(np.abs(np.subtract(sa[k]["values"], sb[k]["values"]))) > atol:
            return "different"
    return "rounding"


def rounding_classes(idents: dict[str, dict | None], atol: float = SKETCH_ATOL) -> list[dict]:
    """The fingerprints (the keys; values: their identities, None or sketch-less for records
    made before sketches) in classes of data equal up to rounding: two share a class when
    :func:`compare` reads them "identical" or "rounding", transitively. A fingerprint without
    a sketch is a class of its own, ``"sketched": False``. Classes in the keys' order."""
    keys = list(idents)
    parent = {k: k for k in keys}

    def root(k):
        while parent[k] != k:
            k = parent[k]
        return k

    for i, a in enumerate(keys):
        for b in keys[i + 1:]:
            if compare({"sha256": a, **(idents[a] or {})}, {"sha256": b, **(idents[b] or {})},
                       atol) in ("identical", "rounding"):
                parent[root(b)] = root(a)
    out: dict[str, dict] = {}
    for k in keys:
        c = out.setdefault(root(k), {"fingerprints": [], "sketched": True})
        c["fingerprints"].append(k)
        c["sketched"] = c["sketched"] and bool((idents[k] or {}).get("sketch"))
    return list(out.values())
