"""Datasets of the gesture experiment: the procedural protocol, or a folder of the user's takes.

Thesis §5.4.5 (lines 3253-3260): ~12 minutes at 90 Hz (over 64 000 frames), split 80 / 20 at
random "uniformly sampled from all gestures", the training part augmented with six copies per
frame (~365 000 examples). Our protocol (:class:`GestureDataConfig`) keeps the sizes and
changes the split: the test takes come from **players never seen in training** (the thesis's
split may put one player's strikes on both sides, which flatters the recogniser); a separate
set of validation players gives the logged validation loss (nothing is tuned on the test
takes), and idle-only takes measure false triggers. All takes come from
:mod:`gfnn.gesture.procedural` with seeds fixed here, each take one player.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path

from gfnn.gesture.augment import AugmentConfig, augment_all
from gfnn.gesture.recording import (NONE, Recording, RecordingError, RecordingWarning, load_csv, load_npz, ramp,
                                    scale_problem)


@dataclass(frozen=True)
class GestureDataConfig:
    """Sizes and seeds of the procedural protocol (defaults: the thesis's sizes)."""

    seed: int = 0
    train_takes: int = 16
    val_takes: int = 3
    test_takes: int = 12
    idle_takes: int = 4
    take_seconds: float = 36.0  # 16 x 36 s = 9.6 min of training data: the thesis's 80 % of 12 min
    idle_seconds: float = 60.0
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    #: when the simulated button is pressed: at the wind-up (the protocol) or at the cut
    #: (the amendment of 2026-12-20 20:30, docs/results/gesture_protocol.md §5)
    label_onset: str = "windup"

    def __post_init__(self) -> None:
        if self.label_onset not in LABEL_ONSETS:
            raise ValueError(f"GestureDataConfig.label_onset must be one of {LABEL_ONSETS}, got {self.label_onset!r}")
        if self.train_takes < 1 or self.val_takes < 0 or self.test_takes < 0 or self.idle_takes < 0:
            raise ValueError("GestureDataConfig: need train_takes >= 1 and non-negative other counts")
        if self.take_seconds <= 1 or self.idle_seconds <= 1:
            raise ValueError("GestureDataConfig: takes must last more than a second")

    def to_dict(self) -> dict:
        return asdict(self)

    def hash(self, generator_cfg=None) -> str:
        """Identity of the protocol's data. ``label_onset`` enters only when it is not the
        default, so the hash of the first registered runs still names the same data."""
        from gfnn.gesture.procedural import StrikeGeneratorConfig, config_json

        d = self.to_dict()
        if d["label_onset"] == "windup":
            del d["label_onset"]
        text = json.dumps({"data": d, "generator": json.loads(config_json(
            generator_cfg or StrikeGeneratorConfig()))}, sort_keys=True, default=list)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


LABEL_ONSETS = ("windup", "cut")


def relabel_onset(rec: Recording, onset: str) -> Recording:
    """A procedural take with its button presses moved to ``onset`` (``"windup"``: as
    generated; ``"cut"``: each press moved from the wind-up's start to the cut's start, keeping
    its timing error, the release unchanged; the wind-up becomes No gesture). Progress is again
    linear from press to release. Needs the generator's ``meta["strikes"]``."""
    if onset not in LABEL_ONSETS:
        raise ValueError(f"onset must be one of {LABEL_ONSETS}, got {onset!r}")
    if onset == "windup":
        return rec
    strikes = rec.meta.get("strikes")
    if strikes is None:
        raise RecordingError(f"recording {rec.name!r}: relabelling needs the generator's meta['strikes']")
    labels = rec.labels.copy()
    prog = rec.progress.copy()
    for s in strikes:  # one entry per gesture
        a, b = s["start"], s["stop"]
        new = min(max(s["cut_start"] + (a - s["motion_start"]), a), b - 4)
        k = labels[a] if b > a else NONE
        labels[a:b], prog[a:b] = NONE, 0.0
        labels[new:b] = k
        prog[new:b] = ramp(b - new)
    out = Recording(rec.positions, rec.rotations, labels, prog, fps=rec.fps, valid=rec.valid, name=rec.name,
                    meta={**rec.meta, "label_onset": onset})
    return out


#: Seed streams of the four splits: distinct players in each.
SPLITS = {"train": 0, "val": 1, "test": 2, "idle": 3}


def procedural_split(cfg: GestureDataConfig, split: str, generator_cfg=None) -> list[Recording]:
    """One split's takes (unaugmented), deterministic in ``cfg.seed``."""
    from gfnn.gesture.procedural import StrikeGeneratorConfig, generate_dataset

    gcfg = generator_cfg or StrikeGeneratorConfig()
    n = {"train": cfg.train_takes, "val": cfg.val_takes, "test": cfg.test_takes, "idle": cfg.idle_takes}[split]
    seconds = cfg.idle_seconds if split == "idle" else cfg.take_seconds
    seed = 1000 * cfg.seed + SPLITS[split]
    recs = generate_dataset(seed, n, seconds, gcfg, idle_only=split == "idle", prefix=split) if n else []
    return [relabel_onset(r, cfg.label_onset) for r in recs]


def procedural_data(cfg: GestureDataConfig = GestureDataConfig(), generator_cfg=None) -> dict[str, list[Recording]]:
    """``{"train": augmented takes, "val", "test", "idle"}`` of the protocol."""
    out = {s: procedural_split(cfg, s, generator_cfg) for s in SPLITS}
    out["train"] = augment_all(out["train"], cfg.seed, cfg.augment)
    return out


def load_takes(folder: str | Path, units: str = "cm") -> list[Recording]:
    """Every ``*.npz`` and ``*.csv`` take in ``folder`` (sorted by name). A take whose hands are
    not a person's reach from the head (:func:`~gfnn.gesture.recording.scale_problem`: the
    wrong ``units``) is a :class:`~gfnn.gesture.recording.RecordingWarning`, and so is a folder
    mixing takes converted from motion capture (``meta.source == "mocap"``) with tracked ones,
    and a take of 2 s or more without a No-gesture frame (a button-scheme CSV missing its
    ``button`` column reads that way)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise RecordingError(f"{folder}: not a folder of takes (*.npz, *.csv)")
    files = sorted([*folder.glob("*.npz"), *folder.glob("*.csv")])
    if not files:
        raise RecordingError(f"{folder}: no *.npz or *.csv takes found")
    takes = [load_npz(f) if f.suffix == ".npz" else load_csv(f, units=units) for f in files]
    kinds: dict[str, list[str]] = {}
    for f, rec in zip(files, takes):
        if (msg := scale_problem(rec)) is not None:
            warnings.warn(msg, RecordingWarning, stacklevel=2)
        if rec.seconds >= 2.0 and not (rec.labels == NONE).any():
            warnings.warn(f"{f}: every frame of its {rec.seconds:.1f} s is labelled a strike (no No-gesture frame): "
                          "label the idle frames 'none', or, if 'label' names the gesture shown while a button marks "
                          "when it is performed, add that 'button' column (docs/gesture.md)", RecordingWarning,
                          stacklevel=2)
        kinds.setdefault("motion capture" if rec.meta.get("source") == "mocap" else "tracked devices", []).append(f.name)
    if len(kinds) > 1:
        mocap, tracked = kinds["motion capture"], kinds["tracked devices"]
        warnings.warn(f"{folder}: {len(mocap)} take(s) from motion capture (e.g. {mocap[0]}) beside {len(tracked)} "
                      f"from tracked devices (e.g. {tracked[0]}); their device rotations are expressed differently "
                      "(docs/gesture.md, 'From motion capture'): train on takes of one source", RecordingWarning,
                      stacklevel=2)
    return takes


def split_takes(takes: list[Recording], val_fraction: float = 0.1) -> tuple[list[Recording], list[Recording]]:
    """Whole takes to training and validation (every ``round(1 / val_fraction)``-th take)."""
    if not 0 <= val_fraction < 1:
        raise ValueError(f"val_fraction must be in [0, 1), got {val_fraction}")
    if val_fraction == 0 or len(takes) < 2:
        return list(takes), []
    every = max(2, round(1 / val_fraction))
    val = [t for i, t in enumerate(takes) if i % every == every - 1]
    return [t for i, t in enumerate(takes) if i % every != every - 1], val
