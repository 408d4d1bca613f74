"""Locomotion datasets: (x, gamma, y) examples from the procedural dog (default), the real
dog clips, or any folder of BVH files (thesis §4.2 and §4.4, lines 2022-2126, 2211-2327).

Sources (``source`` argument / ``--data``):

* ``"synthetic"``: :func:`gfnn.motion.procedural.generate` - a training take of
  ``minutes`` (default 20, about the thesis's 28 000 training examples) with ``seed`` and a
  separate test take of ``test_minutes`` (default 3.5, the thesis's ~15 %) with ``seed +
  10 000``; the generator configuration hash is recorded.
* ``"dog"``: :func:`gfnn.motion.dog.load_dog` (the MANN dog clips, 60 -> 24 fps, cm), split
  by whole takes with :func:`gfnn.motion.dog.dog_split` (``test_fraction`` 0.15).
* a path: a dataset TOML (:class:`gfnn.motion.dataset.DatasetConfig`), a folder holding
  ``dataset.toml``, or a bare folder of BVH files in the internal convention (cm, y up,
  facing +z) whose joints are the 27 dog joints. The feature sizes follow the skeleton: a
  skeleton of J joints gives ``24 + 24 + 6 J`` inputs.

Examples never straddle clips; the split is by take, never by frame. ``mirror=True``
adds left/right mirrored copies of the *training* takes (MANN mirrors its data; the
thesis does not say, so it is off by default).

Normalisation (:func:`normalization`): mean per column; the std pooled over groups of
columns that hold one quantity, ``pooling="block"`` by default (PFNN's choice): every layout
block shares one std. A block is one quantity in one unit (cm, cm/s, unit vectors, rad);
pooling keeps its proportions, so the squared error of eq. 4.6 weighs a centimetre the
same on every joint, and - decisive at runtime - an input that the control pushes beyond
the data (a sharp requested turn puts the future trajectory's lateral components far out)
stays a moderate number of *block* standard deviations instead of many standard
deviations of a nearly constant column. Per-column std (``"none"``) turns the columns that
hardly vary (the root joint's own position, end-site rotations, the forward/cos parts of
near-future directions) into high-variance noise.

``pooling="component"`` pools the planar blocks (``traj_pos``, ``traj_dir``,
``root_disp``) per component (forward / lateral, cos / sin) over the trajectory samples
and the other blocks whole. It weighs lateral errors more (lateral root displacement std
0.97 cm/frame vs 4.6 forward on the procedural data, 3.35 pooled) but makes controlled
inputs extreme: in a sanity run (128-unit GFNN, 8 000 steps; not a result) the normalised
input reached |z| = 15.8 within 2 s of the evaluation path against 3.3 with block pooling,
and the rollout diverged. It is kept as an ablation.

Constant columns (``r^t_0 = 0``, ``d^t_0 = (1, 0)`` and their output twins) equal their
mean and normalise to exactly 0; a group of only constant columns gets std 1.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gfnn.fsutil import atomic_path, read_text
from gfnn.locomotion.features import (LocomotionFeatures, LocomotionSpec, extract_features,
                                      input_layout, output_layout)

__all__ = ["LocomotionData", "build_dataset", "load_clips", "normalization", "pooled_stats", "pooling_groups",
           "POOLINGS", "skeleton_dict", "read_split_file", "split_file_of",
           "SYNTHETIC_TEST_SEED_OFFSET"]

log = logging.getLogger("gfnn.locomotion")

SYNTHETIC_TEST_SEED_OFFSET = 10_000


@dataclass
class LocomotionData:
    """Train/test examples plus where they came from."""

    x_train: np.ndarray
    y_train: np.ndarray
    x_test: np.ndarray
    y_test: np.ndarray
    clip_train: np.ndarray        # (N,) index into ``clips_train`` per example
    clip_test: np.ndarray
    frame_train: np.ndarray       # (N,) frame t of each example in its clip
    frame_test: np.ndarray
    clips_train: list[str]
    clips_test: list[str]
    spec: LocomotionSpec
    source: dict = field(default_factory=dict)
    skeleton: dict = field(default_factory=dict)   # names, parents, offsets (cm) for BVH

    @property
    def input_layout(self):
        return input_layout(self.spec)

    @property
    def output_layout(self):
        return output_layout(self.spec)

    def summary(self) -> dict:
        return {"train_examples": int(len(self.x_train)), "test_examples": int(len(self.x_test)),
                "train_clips": list(self.clips_train), "test_clips": list(self.clips_test),
                "source": dict(self.source)}

    # -- cache ---------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> Path:
        """Atomic ``.npz`` (no pickle: metadata as a JSON string array)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {"clips_train": self.clips_train, "clips_test": self.clips_test,
                "spec": self.spec.to_dict(), "source": self.source, "skeleton": self.skeleton}
        with atomic_path(path, suffix=".tmp.npz") as tmp:
            np.savez(tmp, x_train=self.x_train, y_train=self.y_train, x_test=self.x_test,
                     y_test=self.y_test, clip_train=self.clip_train, clip_test=self.clip_test,
                     frame_train=self.frame_train, frame_test=self.frame_test,
                     meta=np.asarray(json.dumps(meta)))
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> LocomotionData:
        """A file written by :meth:`save`; anything else (damaged, truncated, another npz)
        raises ``ValueError`` naming the file and what is wrong with it."""
        need = ("x_train", "y_train", "x_test", "y_test", "clip_train", "clip_test", "frame_train",
                "frame_test", "meta")
        try:
            with np.load(path, allow_pickle=False) as z:
                missing = [k for k in need if k not in z.files]
                if missing:
                    raise ValueError(f"no array(s) {', '.join(missing)}")
                meta = json.loads(str(z["meta"]))
                arrays = {k: z[k] for k in need if k != "meta"}
            for k in ("spec", "clips_train", "clips_test", "source"):
                if k not in meta:
                    raise ValueError(f"meta has no field {k!r}")
            spec = LocomotionSpec.from_dict(meta["spec"])
            clips = {"train": list(meta["clips_train"]), "test": list(meta["clips_test"])}
            _check_arrays(arrays, clips, input_layout(spec).size, output_layout(spec).size)
            return cls(spec=spec, clips_train=clips["train"], clips_test=clips["test"], source=meta["source"],
                       skeleton=meta.get("skeleton", {}), **arrays)
        except FileNotFoundError:
            raise
        except (ValueError, OSError, KeyError, TypeError, AttributeError, EOFError, zipfile.BadZipFile) as exc:
            raise ValueError(f"{path}: not a readable locomotion dataset file ({exc})") from None


def _check_arrays(arrays: dict[str, np.ndarray], clips: dict[str, list], n_in: int, n_out: int) -> None:
    """The shapes, kinds and values :meth:`LocomotionData.load` accepts (ValueError naming
    the array): ``x`` (N, n_in) and ``y`` (N, n_out) finite numbers, ``clip`` indices into the
    split's clip list, ``frame`` integers; at least one training example."""
    for split in ("train", "test"):
        n = None
        for k, width in (("x", n_in), ("y", n_out), ("clip", None), ("frame", None)):
            name, a = f"{k}_{split}", arrays[f"{k}_{split}"]
            shape_ok = a.ndim == 2 and a.shape[1] == width if width else a.ndim == 1
            if not shape_ok or a.dtype.kind not in ("fiu" if width else "iu"):
                raise ValueError(f"array {name} has shape {a.shape} and dtype {a.dtype}, expected "
                                 f"{'numbers' if width else 'integers'} of shape (N{f', {width}' if width else ''})")
            if n is not None and len(a) != n:
                raise ValueError(f"array {name} has {len(a)} rows, x_{split} has {n}")
            n = len(a)
            if width and not np.isfinite(a).all():
                r, c = np.argwhere(~np.isfinite(a))[0]
                raise ValueError(f"array {name} is not finite (row {r}, column {c})")
        c = arrays[f"clip_{split}"]
        if len(c) and (c.min() < 0 or c.max() >= len(clips[split])):
            raise ValueError(f"array clip_{split} indexes clips outside [0, {len(clips[split])})")
    if not len(arrays["x_train"]):
        raise ValueError("no training examples")


def skeleton_dict(skeleton) -> dict:
    return {"names": list(skeleton.names), "parents": [int(p) for p in skeleton.parents],
            "offsets": np.asarray(skeleton.offsets, dtype=float).round(6).tolist()}


# ---------------------------------------------------------------------------------------
# clips from each source
# ---------------------------------------------------------------------------------------
def _spec_for(skeleton, roles=None, base: LocomotionSpec | None = None) -> LocomotionSpec:
    base = base or LocomotionSpec()
    names = tuple(skeleton.names)
    if names == tuple(base.joint_names) and roles is None:
        return base
    if roles is None:
        raise ValueError("the clips' joints are not the dog's: give a dataset TOML with [roles] "
                         "(root, feet, spine, lateral) so the features know the skeleton")
    return LocomotionSpec(past=base.past, future=base.future, step=base.step, fps=base.fps,
                          joint_names=names, parents=tuple(int(p) for p in skeleton.parents),
                          root=roles.root, spine=tuple(tuple(p) for p in roles.spine),
                          lateral=tuple(tuple(p) for p in roles.lateral),
                          feet=tuple(roles.feet), facing_window_s=base.facing_window_s)


def load_clips(source: str, *, minutes: float = 20.0, test_minutes: float = 3.5, seed: int = 0,
               test_fraction: float = 0.15, spec: LocomotionSpec | None = None, generator_config=None
               ) -> tuple[dict, dict, LocomotionSpec, dict, dict]:
    """``(train clips, test clips, spec, source info, skeleton dict)``; clips are Motions."""
    spec = spec or LocomotionSpec()
    if source == "synthetic":
        from gfnn.motion.procedural import GeneratorConfig, config_hash, config_json, generate

        cfg = generator_config or GeneratorConfig(fps=spec.fps)
        tr = generate(minutes=minutes, seed=seed, config=cfg)
        te = generate(minutes=test_minutes, seed=seed + SYNTHETIC_TEST_SEED_OFFSET, config=cfg)
        info = {"kind": "synthetic", "generator_config_hash": config_hash(cfg),
                "generator_config": json.loads(config_json(cfg)), "minutes": minutes,
                "test_minutes": test_minutes, "seed": seed,
                "test_seed": seed + SYNTHETIC_TEST_SEED_OFFSET}
        return ({f"synthetic_seed{seed}": tr.motion}, {f"synthetic_seed{seed + SYNTHETIC_TEST_SEED_OFFSET}": te.motion},
                spec, info, skeleton_dict(tr.motion.skeleton))
    if source == "dog":
        from gfnn.motion.dog import dog_dir, dog_split, load_dog

        clips = load_dog(fps=spec.fps)
        train, test = dog_split(test_fraction=test_fraction, seed=seed)
        info = {"kind": "dog", "path": str(dog_dir()), "test_fraction": test_fraction, "split_seed": seed,
                "licence": "CC BY-NC 4.0, Zhang, Starke, Komura and Saito 2018 (MANN)"}
        sk = next(iter(clips.values())).skeleton
        return ({n: clips[n] for n in train}, {n: clips[n] for n in test}, _spec_for(sk, None, spec),
                info, skeleton_dict(sk))
    from gfnn.motion.dataset import DatasetConfig, JointRoles, load_dataset, split_by_take

    p = Path(source)
    toml = dataset_toml_of(source)
    if toml is not None:
        p = toml
        cfg = DatasetConfig.from_toml(p)
        # a TOML without [roles] (or with only the defaults) on the dog's skeleton uses the dog's
        roles = None if cfg.roles == JointRoles() else cfg.roles
        frac, split_seed = cfg.test_fraction, cfg.seed   # the dataset's own split ([split])
    elif p.is_dir():
        cfg = DatasetConfig(path=p, fps=spec.fps)
        roles = None
        frac, split_seed = test_fraction, seed           # a bare folder: the caller's split
    elif p.is_file():
        raise ValueError(f"--data {source!r}: a single file; give the folder holding the BVH files (every "
                         "take in it is used) or a dataset TOML (docs/motion.md)")
    else:
        raise FileNotFoundError(f"--data {source!r}: not 'synthetic', 'dog', a dataset TOML or a folder")
    if abs(cfg.fps - spec.fps) > 1e-6:   # (0, the file's own rate, too)
        log.warning("%s: fps = %g ignored: the locomotion features are sampled at %g fps (TS = %d frames, "
                    "thesis §4.2); the clips are resampled to that", source, cfg.fps, spec.fps, spec.step)
    cfg.fps = spec.fps
    clips = load_dataset(cfg)
    sk = next(iter(clips.values())).skeleton
    split_file = split_file_of(source)
    info = {"kind": "bvh", "path": str(cfg.path), "glob": cfg.glob}
    if split_file is not None:   # a bare folder that gfnn motion convert-dog wrote: its split
        train, test = read_split_file(split_file, list(clips))
        info["split_file"] = str(split_file)
    else:
        train, test = split_by_take(list(clips), frac, split_seed)
        info.update({"test_fraction": frac, "split_seed": split_seed})
    return ({n: clips[n] for n in train}, {n: clips[n] for n in test}, _spec_for(sk, roles, spec), info,
            skeleton_dict(sk))


def dataset_toml_of(source: str) -> Path | None:
    """The dataset TOML a ``--data`` source names: the file itself, or a folder's
    ``dataset.toml``; None for the other sources."""
    p = Path(source)
    if source in ("synthetic", "dog"):
        return None
    if p.is_dir() and (p / "dataset.toml").is_file():
        return p / "dataset.toml"
    return p if p.is_file() and p.suffix == ".toml" else None


def split_file_of(source: str) -> Path | None:
    """The ``split.json`` that decides a ``--data`` source's take split: a bare folder's (as
    ``gfnn motion convert-dog`` writes it); None for the other sources (a TOML has ``[split]``)."""
    p = Path(source)
    if source in ("synthetic", "dog") or not p.is_dir() or dataset_toml_of(source) is not None:
        return None
    f = p / "split.json"
    return f if f.is_file() else None


def split_decided_by(source: str) -> str | None:
    """What decides a ``--data`` source's split when it is not ``test_fraction`` (None: the
    fraction does): the synthetic data's own test minutes, a dataset TOML's ``[split]`` or a
    bare folder's ``split.json``."""
    if source == "synthetic":
        return "the synthetic data's own test set (--test-minutes)"
    if (toml := dataset_toml_of(source)) is not None:
        return f"{toml}'s [split] (test_fraction, seed)"
    f = split_file_of(source)
    return None if f is None else f"{f} (written by gfnn motion convert-dog)"


def read_split_file(path: Path, names: list[str]) -> tuple[list[str], list[str]]:
    """``(train, test)`` take names from a ``split.json`` (``{"train": [...], "test": [...]}``, as
    ``gfnn motion convert-dog`` writes it); a take of the folder that the file does not list
    trains (with a warning); a listed take the folder lacks is an error naming the file."""
    try:
        obj = json.loads(read_text(path))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: invalid JSON at line {exc.lineno}: {exc.msg}") from None
    lists = {}
    for key in ("train", "test"):
        v = obj.get(key) if isinstance(obj, dict) else None
        if not isinstance(v, list) or not all(isinstance(n, str) for n in v):
            raise ValueError(f"{path}: field {key!r} must be a list of take names")
        missing = sorted(set(v) - set(names))
        if missing:
            raise ValueError(f"{path}: field {key!r} names take(s) the folder has no BVH of: "
                             f"{', '.join(missing[:5])}")
        lists[key] = v
    both = sorted(set(lists["train"]) & set(lists["test"]))
    if both:
        raise ValueError(f"{path}: take(s) in both train and test: {', '.join(both[:5])}")
    unlisted = sorted(set(names) - set(lists["train"]) - set(lists["test"]))
    if unlisted:
        log.warning("%s does not list %d take(s); they train: %s", path, len(unlisted), ", ".join(unlisted[:5]))
    test = sorted(lists["test"])
    return sorted(set(names) - set(test)), test


def _features(clips: dict, spec: LocomotionSpec, mirror: bool,
              dropped: list[str] | None = None) -> tuple[list[LocomotionFeatures], list[str]]:
    """Features of every clip; a clip too short for one example is left out, named in
    ``dropped`` and warned about (a silent gap in the data is worse than a short clip)."""
    feats, names = [], []
    for n, m in clips.items():
        if list(m.skeleton.names) != list(spec.joint_names):
            raise ValueError(f"clip {n!r}: joints differ from the first clip's")
        versions = [(n, m)] + ([(n + ":mirror", m.mirror())] if mirror else [])
        for nn, mm in versions:
            f = extract_features(mm, spec=spec, name=nn)
            if len(f):
                feats.append(f)
                names.append(nn)
            elif nn == n:
                if dropped is not None:
                    dropped.append(n)
    return feats, names


def _stack(feats: list[LocomotionFeatures], spec):
    if not feats:
        return (np.zeros((0, input_layout(spec).size), np.float32), np.zeros((0, output_layout(spec).size), np.float32),
                np.zeros(0, np.int64), np.zeros(0, np.int64))
    x = np.concatenate([f.x for f in feats])
    y = np.concatenate([f.y for f in feats])
    c = np.concatenate([np.full(len(f), i, np.int64) for i, f in enumerate(feats)])
    t = np.concatenate([f.frames for f in feats]).astype(np.int64)
    return x, y, c, t


def build_dataset(source: str = "synthetic", *, minutes: float = 20.0, test_minutes: float = 3.5,
                  seed: int = 0, test_fraction: float = 0.15, mirror: bool = False,
                  spec: LocomotionSpec | None = None, generator_config=None) -> LocomotionData:
    """Examples of ``source`` (module docstring), train and test."""
    tr, te, spec, info, skel = load_clips(source, minutes=minutes, test_minutes=test_minutes, seed=seed,
                                          test_fraction=test_fraction, spec=spec,
                                          generator_config=generator_config)
    dropped: list[str] = []
    ftr, ntr = _features(tr, spec, mirror, dropped)
    fte, nte = _features(te, spec, False, dropped)
    need = spec.past_frames + spec.future_frames + 2
    if not ftr:
        raise ValueError(f"data {source!r}: no training clip is long enough for the features "
                         f"({need} frames needed at {spec.fps:g} fps)")
    if dropped:
        log.warning("data %r: %d clip(s) shorter than the %d frames (%.1f s) one example needs are left out: %s",
                    source, len(dropped), need, need / spec.fps, ", ".join(dropped[:8]))
    if te and not fte:
        log.warning("data %r: every test clip is too short for an example: no validation set", source)
    xtr, ytr, ctr, ttr = _stack(ftr, spec)
    xte, yte, cte, tte = _stack(fte, spec)
    info = {**info, "mirror": mirror}
    if dropped:
        info["too_short_clips"] = dropped
    return LocomotionData(xtr, ytr, xte, yte, ctr, cte, ttr, tte, ntr, nte, spec, info, skel)


def data_key(**kw) -> str:
    """Hash of the arguments that define a dataset (cache key)."""
    return hashlib.sha256(json.dumps(kw, sort_keys=True, default=str).encode()).hexdigest()[:16]


POOLINGS = ("component", "block", "none")
PLANAR_BLOCKS = ("traj_pos", "traj_dir", "root_disp")


def pooling_groups(layout, pooling: str = "block") -> tuple[np.ndarray, list[str]]:
    """Group id per column and the group names (see the module docstring)."""
    if pooling not in POOLINGS:
        raise ValueError(f"pooling must be one of {POOLINGS}, got {pooling!r}")
    g = np.empty(layout.size, np.int64)
    names: list[str] = []
    for b in layout.blocks:
        if pooling == "none":
            for c in range(b.size):
                g[b.offset + c] = len(names)
                names.append(f"{b.name}[{c}]")
        elif pooling == "component" and b.name in PLANAR_BLOCKS and b.size % 2 == 0:
            for c, comp in enumerate(("forward", "left") if b.name != "traj_dir" else ("cos", "sin")):
                g[b.offset + c:b.stop:2] = len(names)
                names.append(f"{b.name}/{comp}")
        else:
            g[b.slice] = len(names)
            names.append(b.name)
    return g, names


def pooled_stats(x: np.ndarray, layout, pooling: str = "block", eps: float = 1e-6):
    """:class:`gfnn.runtime.normalize.NormStats` with the std pooled over
    :func:`pooling_groups` (pooled std = sqrt of the mean per-column variance of a group)."""
    from gfnn.runtime.normalize import NormStats

    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != layout.size or len(x) < 1:
        raise ValueError(f"x must have shape (N >= 1, {layout.size}), got {x.shape}")
    if not np.isfinite(x).all():
        raise ValueError("data is not finite; clean it before computing statistics")
    groups, names = pooling_groups(layout, pooling)
    mean, var = x.mean(0), x.var(0)
    const_col = np.sqrt(var) <= eps * np.maximum(1.0, np.abs(mean))
    n = len(names)
    cnt = np.bincount(groups, minlength=n)
    gvar = np.bincount(groups, weights=var, minlength=n) / cnt
    gconst = np.bincount(groups, weights=(~const_col).astype(float), minlength=n) == 0
    std = np.where(gconst[groups], 1.0, np.sqrt(gvar[groups]))
    pooled = [nm for k, nm in enumerate(names) if cnt[k] > 1]
    return NormStats(mean, std, pooled, gconst[groups])   # "constant": std set to 1


def normalization(x: np.ndarray, y: np.ndarray, spec: LocomotionSpec | None = None,
                  pooling: str = "block"):
    """``(input NormStats, output NormStats)`` (module docstring)."""
    s = spec or LocomotionSpec()
    return pooled_stats(x, input_layout(s), pooling), pooled_stats(y, output_layout(s), pooling)
