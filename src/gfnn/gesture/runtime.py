"""Numpy runtime of the gesture recogniser: model files, batched and streaming inference.

No torch here (a test checks it): a game or a VR client loads ``<name>.json`` +
``<name>.safetensors`` and runs the dilated-convolution stack of eq. 5.4-5.5
(:mod:`gfnn.gesture.model`) frame by frame.

* :func:`predict_logits` evaluates a whole take at once; frames before the first are taken as
  the first frame repeated (the training convention), so frame ``t``'s result equals the
  streaming result after ``t + 1`` steps. :func:`predict_recording` runs it on a take the way
  the streaming recogniser sees it (nothing starts before head and hand are both tracked).
* :class:`GestureRecognizer` is the per-frame module of §5.4 (lines 2897-2926): each
  ``step`` takes one tracked sample of head and hands and returns the current gesture label
  and its progress. It keeps the body-frame filter state (eq. 5.1) and, per layer, a ring of
  the last ``(k_i - 1) d_i + 1`` inputs (``(K - 1) K^i + 1`` for the dilated stack), so a frame
  costs one small matrix product per tap. The window and single-frame MLPs of
  :mod:`gfnn.gesture.arch` run on the same code (other taps and dilations).
  A missing or non-finite sample is replaced by the last valid one (a warning counter is
  kept); the recogniser never returns NaN.

File format (``format: "gfnn-gesture"``, version 1): the JSON header holds the architecture
(:class:`~gfnn.gesture.model.GestureNetConfig` fields), the feature layout, the body-frame
settings, the class weights and training provenance (``model.arch``: ``dilated`` when absent);
the safetensors file holds ``layer{i}.weight (taps, D_in, D_out)``, ``layer{i}.bias``,
``input.mean``, ``input.std``, with the tensor file's sha256 in the header. Loading checks every
field and names it on error.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gfnn.fsutil import atomic_write_bytes
from gfnn.gesture.arch import ARCHITECTURES, layer_geometry, receptive_field
from gfnn.gesture.body import TAU_THESIS, BodyFilter
from gfnn.gesture.features import HAND, HEAD, IDENTITY, LAYOUT, features_from_body, hand_in_body
from gfnn.io.modelfile import ModelFileError, check_dropout, model_file_of, model_paths, sha256_file
from gfnn.runtime.normalize import MIN_STD

FORMAT = "gfnn-gesture"
FORMAT_VERSION = 1


# ------------------------------------------------------------------------------------ files

def save_gesture_model(path: str | os.PathLike, config: dict, tensors: dict[str, np.ndarray],
                       meta: dict | None = None) -> Path:
    """Write header + tensors atomically (tensors first). ``config``: a GestureNetConfig dict
    plus ``body`` settings; ``tensors``: the names listed in the module docstring."""
    from safetensors.numpy import save as st_save

    jpath, spath = model_paths(path)
    arrays = {k: np.ascontiguousarray(np.asarray(v, dtype=np.float32)) for k, v in tensors.items()}
    for k, a in arrays.items():
        if not np.isfinite(a).all():
            raise ValueError(f"save_gesture_model: tensor {k} contains NaN or Inf")
    expect = _expected(config)
    if set(arrays) != set(expect):
        raise ValueError(f"save_gesture_model: tensors {sorted(set(arrays) ^ set(expect))} do not match the config")
    data = st_save(arrays, metadata={"format": FORMAT})
    header = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "model": config,
        "layout": json.loads(LAYOUT.to_json()), "meta": meta or {},
        "tensors": {"file": spath.name, "sha256": hashlib.sha256(data).hexdigest(),
                    "index": {k: list(a.shape) for k, a in arrays.items()}},
    }
    atomic_write_bytes(spath, data)
    atomic_write_bytes(jpath, (json.dumps(header, indent=1) + "\n").encode("utf-8"))
    return jpath


def _geometry(cfg: dict) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """Taps and dilations per layer of a header's ``model`` (no ``arch``: a version-1 file of
    the dilated stack)."""
    return layer_geometry(cfg.get("arch", "dilated"), cfg["kernel"], len(cfg["hidden"]) + 1)


def _expected(cfg: dict) -> dict[str, tuple[int, ...]]:
    sizes = [cfg["in_features"], *cfg["hidden"], len(cfg["labels"])]
    out = {"input.mean": (cfg["in_features"],), "input.std": (cfg["in_features"],)}
    for i, (k, a, b) in enumerate(zip(_geometry(cfg)[0], sizes[:-1], sizes[1:])):
        out[f"layer{i}.weight"] = (k, a, b)
        out[f"layer{i}.bias"] = (b,)
    return out


@dataclass
class GestureModel:
    """A loaded recogniser: numpy weights and the header."""

    weights: list[np.ndarray]
    biases: list[np.ndarray]
    mean: np.ndarray
    std: np.ndarray
    config: dict
    meta: dict

    @property
    def kernel(self) -> int:
        """The base kernel ``K`` (the dilated stack's taps per layer)."""
        return int(self.config["kernel"])

    @property
    def arch(self) -> str:
        return str(self.config.get("arch", "dilated"))

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(self.config["labels"])

    @property
    def fps(self) -> float:
        """The frame rate of the takes it was trained on (its body filter and features assume it)."""
        return float(self.config.get("body", {}).get("fps", 90.0))

    @property
    def taps(self) -> list[int]:
        return [int(w.shape[0]) for w in self.weights]

    @property
    def dilations(self) -> list[int]:
        return list(_geometry(self.config)[1])

    @property
    def receptive_field(self) -> int:
        return receptive_field(self.taps, self.dilations)

    @property
    def parameters(self) -> int:
        return int(sum(w.size + b.size for w, b in zip(self.weights, self.biases)))

    @property
    def multiply_adds(self) -> int:
        """Per streamed frame: one product per tap and layer (the normalisation not counted)."""
        return int(sum(w.size for w in self.weights))

    def normalise(self, x: np.ndarray) -> np.ndarray:
        clip = float(self.config["clip"])
        return np.clip((x - self.mean) / self.std, -clip, clip)


def load_gesture_model(path: str | os.PathLike, verify: bool = True) -> GestureModel:
    """Read and validate a gesture model file (``.json``, ``.safetensors``, the stem, or a run
    folder holding ``model.json``)."""
    from safetensors.numpy import load_file

    jpath, spath = model_paths(model_file_of(path))
    try:
        header = json.loads(jpath.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ModelFileError(jpath, None, "no such model file (give the model's .json, or its run folder)") from None
    except (OSError, ValueError) as exc:  # ValueError: bad JSON or bytes that are not UTF-8
        raise ModelFileError(jpath, None, f"not a readable JSON header ({exc})") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ModelFileError(jpath, "format", f"expected {FORMAT!r}, got {header.get('format') if isinstance(header, dict) else header!r}")
    if isinstance(header.get("format_version"), bool) or header.get("format_version") != FORMAT_VERSION:
        raise ModelFileError(jpath, "format_version", f"expected {FORMAT_VERSION}, got {header.get('format_version')!r}")
    cfg = header.get("model")
    need: dict[str, Any] = {"in_features": int, "hidden": list, "kernel": int, "clip": (int, float), "labels": list}
    if not isinstance(cfg, dict):
        raise ModelFileError(jpath, "model", "missing or not an object")
    for k, typ in need.items():
        if not isinstance(cfg.get(k), typ) or isinstance(cfg.get(k), bool):
            raise ModelFileError(jpath, f"model.{k}", f"missing or of the wrong type ({cfg.get(k)!r})")
    from gfnn.behaviour.directions import LABELS

    if cfg["labels"] != list(LABELS):
        raise ModelFileError(jpath, "model.labels", f"must be {list(LABELS)} (this runtime's vocabulary), got {cfg['labels']!r}")
    if not cfg["hidden"] or not all(isinstance(h, int) and not isinstance(h, bool) and h > 0 for h in cfg["hidden"]):
        raise ModelFileError(jpath, "model.hidden", f"must be positive integers, got {cfg['hidden']!r}")
    if cfg["kernel"] < 2:
        raise ModelFileError(jpath, "model.kernel", f"must be >= 2, got {cfg['kernel']}")
    if cfg.get("arch", "dilated") not in ARCHITECTURES:
        raise ModelFileError(jpath, "model.arch", f"must be one of {list(ARCHITECTURES)}, got {cfg.get('arch')!r}")
    if not (np.isfinite(cfg["clip"]) and 0 < cfg["clip"] <= float(np.finfo(np.float32).max)):
        raise ModelFileError(jpath, "model.clip", f"must be a positive float32 number, got {cfg['clip']!r}")
    check_dropout(cfg, jpath)
    if cfg["in_features"] != LAYOUT.size:
        raise ModelFileError(jpath, "model.in_features", f"this runtime computes {LAYOUT.size} features, got {cfg['in_features']}")
    body = cfg.get("body", {})
    if not isinstance(body, dict):
        raise ModelFileError(jpath, "model.body", "not an object")
    unknown = sorted(set(body) - {"fps", "tau", "rotation", "q_ref"})
    if unknown:   # a misspelt key would silently fall back to a default feature setting
        raise ModelFileError(jpath, f"model.body.{unknown[0]}", "unknown key (known: fps, tau, rotation, q_ref)")
    q_ref = body.get("q_ref", [0.0, 0.0, 0.0, 1.0])
    if (not isinstance(q_ref, list) or len(q_ref) != 4
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in q_ref)
            or not np.isfinite(q_ref).all() or not abs(float(np.linalg.norm(q_ref)) - 1.0) <= 1e-3):
        raise ModelFileError(jpath, "model.body.q_ref", f"must be a unit quaternion [x, y, z, w], got {q_ref!r}")
    for key, lo in (("fps", 0.0), ("tau", -1e-12)):
        v = body.get(key, 1.0)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v <= lo:
            raise ModelFileError(jpath, f"model.body.{key}", f"must be a {'positive' if lo == 0 else 'non-negative'} number, got {v!r}")
    if body.get("rotation", "yaw") not in ("yaw", "full"):
        raise ModelFileError(jpath, "model.body.rotation", f"must be 'yaw' or 'full', got {body.get('rotation')!r}")
    if not spath.exists():
        raise ModelFileError(spath, None, "tensor file not found")
    if not isinstance(header.get("tensors", {}), dict):
        raise ModelFileError(jpath, "tensors", f"must be an object with the tensor file's sha256, got "
                             f"{str(header.get('tensors'))[:40]!r}")
    if verify:
        want = (header.get("tensors") or {}).get("sha256")
        if want != sha256_file(spath):
            raise ModelFileError(spath, "tensors.sha256", "tensor file does not match its header (modified or truncated)")
    try:
        t = load_file(str(spath))
    except Exception as exc:  # safetensors raises its own error types
        raise ModelFileError(spath, None, f"unreadable tensor file ({exc})") from None
    expect = _expected(cfg)
    for k, shape in expect.items():
        if k not in t:
            raise ModelFileError(spath, k, "tensor missing")
        if tuple(t[k].shape) != tuple(shape):
            raise ModelFileError(spath, k, f"shape {tuple(t[k].shape)}, expected {tuple(shape)}")
    extra = set(t) - set(expect)
    if extra:
        raise ModelFileError(spath, sorted(extra)[0], "unexpected tensor")
    for k, v in t.items():
        if not np.isfinite(v).all():
            raise ModelFileError(spath, k, "contains NaN or Inf")
    if not (t["input.std"] >= MIN_STD).all():
        raise ModelFileError(spath, "input.std", f"must be >= {MIN_STD:g} (a zero or tiny std makes 0/0 or Inf)")
    n = len(cfg["hidden"]) + 1
    f64 = {k: v.astype(np.float64) for k, v in t.items()}
    return GestureModel([f64[f"layer{i}.weight"] for i in range(n)], [f64[f"layer{i}.bias"] for i in range(n)],
                        f64["input.mean"], f64["input.std"], cfg, header.get("meta") or {})


# ------------------------------------------------------------------------------ inference

def _layer(h: np.ndarray, w: np.ndarray, b: np.ndarray, dil: int) -> np.ndarray:
    """Valid causal dilated convolution over axis -2: (..., T, Din) -> (..., T - (K-1) dil, Dout)."""
    k = w.shape[0]
    n = h.shape[-2] - (k - 1) * dil
    out = np.broadcast_to(b, (*h.shape[:-2], n, w.shape[2])).copy()
    for j in range(k):  # taps (4; 64 in the window MLP's first layer), not frames
        out += h[..., j * dil: j * dil + n, :] @ w[j]
    return out


def predict_logits(model: GestureModel, feats: np.ndarray) -> np.ndarray:
    """Logits ``(T, S + 1)`` of a take's features ``(T, D)`` (first frame repeated before it)."""
    feats = np.asarray(feats, dtype=np.float64)
    pad = np.repeat(feats[:1], model.receptive_field - 1, axis=0)
    h = model.normalise(np.concatenate([pad, feats]))
    n = len(model.weights)
    for i, (w, b, d) in enumerate(zip(model.weights, model.biases, model.dilations)):
        h = _layer(h, w, b, d)
        if i < n - 1:
            h = np.tanh(h)
    return h


def start_frame(rec) -> int | None:
    """First frame with both head and hand tracked (where a recogniser starts), or None."""
    both = rec.valid[:, HEAD] & rec.valid[:, HAND]
    return int(np.argmax(both)) if both.any() else None


def predict_recording(model: GestureModel, rec, **feature_kw) -> np.ndarray:
    """Logits ``(T, S + 1)`` of a :class:`~gfnn.gesture.recording.Recording`, equal to the
    streaming recogniser's frame by frame: frames before :func:`start_frame` get the
    No-gesture logits (all strikes at -inf-like -30, progress -30); the features from there on
    are those of the take cut at that frame. ``feature_kw``: ``tau``, ``rotation``, ``q_ref``."""
    from gfnn.gesture.features import recording_features

    out = np.full((len(rec), len(model.labels)), -30.0)
    t0 = start_frame(rec)
    if t0 is not None:
        out[t0:] = predict_logits(model, recording_features(rec.slice(t0, len(rec)), **feature_kw))
    return out


def _sigmoid(x):
    return 0.5 * (1.0 + np.tanh(0.5 * x))


def scores(logits: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(class scores (..., S + 1), progress (...))`` from logits (twin of ``model.probabilities``)."""
    c = _sigmoid(logits[..., :-1])
    return np.concatenate([c, 1.0 - c.max(-1, keepdims=True)], -1), _sigmoid(logits[..., -1])


@dataclass(frozen=True)
class GesturePrediction:
    """One frame's output: class index and id, the nine scores, progress in [0, 1]."""

    index: int
    label: str
    scores: np.ndarray
    progress: float
    valid_input: bool


class GestureRecognizer:
    """Streaming recogniser: ``step(positions (3, 3), rotations (3, 4), valid (3,))`` per frame.

    Devices in :data:`gfnn.gesture.recording.DEVICES` order (head, left, right), scene frame,
    cm, xyzw. Returns a :class:`GesturePrediction`. ``missing_samples`` counts substituted
    samples (a caller can surface tracking trouble).
    """

    def __init__(self, model: GestureModel | str | os.PathLike):
        self.model = model if isinstance(model, GestureModel) else load_gesture_model(model)
        body = self.model.config.get("body", {})
        self.fps = self.model.fps
        self.body = BodyFilter(fps=self.fps, tau=float(body.get("tau", TAU_THESIS)),
                               rotation=str(body.get("rotation", "yaw")))
        self.q_ref = np.asarray(body.get("q_ref", IDENTITY), dtype=np.float64)
        # each layer's taps as one (k * D_in, D_out) matrix: a frame is one product per layer
        self._wflat = [w.reshape(-1, w.shape[-1]) for w in self.model.weights]
        self.reset()

    def reset(self) -> None:
        self.body.reset()
        self._hist: list[np.ndarray] | None = None
        self._hand: tuple[np.ndarray, np.ndarray] | None = None
        self._prev: list[np.ndarray] = []
        self.missing_samples = 0
        self.frames = 0

    def _features(self, positions, rotations, valid) -> tuple[np.ndarray | None, bool]:
        pos = np.asarray(positions, dtype=np.float64).reshape(3, 3)
        rot = np.asarray(rotations, dtype=np.float64).reshape(3, 4)
        ok = np.ones(3, bool) if valid is None else np.asarray(valid, bool).reshape(3)
        ok = ok & np.isfinite(pos).all(-1) & np.isfinite(rot).all(-1) & (np.abs(np.linalg.norm(rot, axis=-1) - 1) < 0.05)
        self.missing_samples += int((~ok[[HEAD, HAND]]).sum())
        if self._hand is None and not (ok[HEAD] and ok[HAND]):
            return None, False  # nothing starts before head and hand are seen together
        origin, frame = self.body.step(pos[HEAD], rot[HEAD], ok[HEAD])
        if ok[HAND]:
            self._hand = (pos[HAND], rot[HAND] / np.linalg.norm(rot[HAND]))
        rel, q = hand_in_body(self._hand[0], self._hand[1], origin, frame, self.q_ref)
        p1 = self._prev[-1] if self._prev else rel
        p2 = self._prev[-2] if len(self._prev) > 1 else p1
        self._prev = [p1, rel]
        # the offline formulas on the last three positions (eq. 5.2): one definition for both paths
        x = features_from_body(np.stack([p2, p1, rel]), np.broadcast_to(q, (3, 4)), self.fps)[-1]
        return x, bool(ok[HEAD] and ok[HAND])

    def network_step(self, h: np.ndarray) -> np.ndarray:
        """The network part of :meth:`step`: one normalised feature frame ``h (D,)`` in, the
        frame's logits out; each layer keeps a ring of its last ``(k_i - 1) d_i + 1`` inputs."""
        m = self.model
        if self._hist is None:  # warm start: the first frame repeated forever (training convention)
            self._hist = []
            v = h
            for i, (w, b, d) in enumerate(zip(m.weights, m.biases, m.dilations)):
                self._hist.append(np.repeat(v[None], (w.shape[0] - 1) * d + 1, axis=0))
                v = v @ w.sum(0) + b
                if i < len(m.weights) - 1:
                    v = np.tanh(v)
        v = h
        n = len(m.weights)
        for i, (wf, b, d) in enumerate(zip(self._wflat, m.biases, m.dilations)):
            ring = self._hist[i]
            ring[:-1] = ring[1:]
            ring[-1] = v
            v = b + ring[::d].reshape(-1) @ wf            # the k taps spaced d apart, in one product
            if i < n - 1:
                v = np.tanh(v)
        return v

    def step(self, positions, rotations, valid=None) -> GesturePrediction:
        self.frames += 1
        x, fresh = self._features(positions, rotations, valid)
        m = self.model
        none = len(m.labels) - 1
        if x is None:  # no hand seen yet
            sc = np.zeros(len(m.labels))
            sc[none] = 1.0
            return GesturePrediction(none, m.labels[none], sc, 0.0, False)
        sc, prog = scores(self.network_step(m.normalise(x)))
        idx = int(np.argmax(sc))
        return GesturePrediction(idx, m.labels[idx], sc, float(prog) if idx != none else 0.0, fresh)
