"""The sword animation data protocol: procedural takes split by actor (thesis §5.6.5).

The thesis records "approximately 15 minutes of motion capture data recorded at 30 frames per
second (over 26 000 frames)" of defensive actions and splits it "80 % for training and 20 %
for evaluation". It does not say how; adjacent frames of one clip are nearly equal, so a
random split of frames would test on the training data. We split by **take**: every take has
its own procedural character actor and player (:mod:`gfnn.sword.procedural`), so the test
takes are performed by fighters the model never saw. Defaults: 24 training takes and 6 test
takes of 30 s (15 minutes, 27 000 frames, 80 / 20: 21 600 training and 5 400 test frames), plus 3 validation takes (their loss is
only logged, never used to pick a model or a step). The three sets come from disjoint seeds.

Users with their own data pass folders of take files (``.npz``, :func:`gfnn.sword.take.save_npz`).
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass, field
from pathlib import Path

from gfnn.fsutil import canonical_json
from gfnn.sword.take import SwordTake, SwordTakeError, load_npz

__all__ = ["SwordDataConfig", "procedural_split", "load_takes", "SPLITS"]

SPLITS = ("train", "val", "test")
_SEED_OFFSET = {"train": 0, "val": 50_000, "test": 100_000}


def _default_generator():
    from gfnn.sword.procedural import SwordGeneratorConfig

    return SwordGeneratorConfig()


@dataclass(frozen=True)
class SwordDataConfig:
    seed: int = 0
    train_takes: int = 24
    val_takes: int = 3
    test_takes: int = 6
    seconds: float = 30.0
    generator: object = field(default_factory=_default_generator)

    def __post_init__(self) -> None:
        for k in ("train_takes", "test_takes"):
            if getattr(self, k) < 1:
                raise ValueError(f"SwordDataConfig.{k} must be >= 1")
        if self.val_takes < 0 or not self.seconds > 1.0:
            raise ValueError("SwordDataConfig: val_takes >= 0 and seconds > 1 required")

    def to_dict(self) -> dict:
        from gfnn.sword.procedural import config_hash

        d = {k: v for k, v in asdict(self).items() if k != "generator"}
        d["generator_hash"] = config_hash(self.generator)
        return d

    def hash(self) -> str:
        return hashlib.sha256(canonical_json(self.to_dict()).encode()).hexdigest()[:12]


def procedural_split(cfg: SwordDataConfig, split: str) -> list[SwordTake]:
    """The takes of one split (deterministic in ``cfg``)."""
    from gfnn.sword.procedural import generate_dataset

    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    n = {"train": cfg.train_takes, "val": cfg.val_takes, "test": cfg.test_takes}[split]
    if n == 0:
        return []
    takes = generate_dataset(cfg.seed + _SEED_OFFSET[split], n, cfg.seconds, cfg.generator)
    for i, t in enumerate(takes):
        t.name = f"{split}{i:02d}"
    return takes


def load_takes(folder: str | Path) -> list[SwordTake]:
    """Every ``*.npz`` take in ``folder`` (sorted by name), checked as the training and
    evaluation data they are: defence takes whose player's sword is tracked somewhere, all of
    one skeleton. Errors name the file."""
    folder = Path(folder)
    if not folder.is_dir():
        raise SwordTakeError(f"{folder}: no such folder (give the folder of .npz takes: gfnn sword generate, "
                             "gfnn sword from-bvh, or your own as gfnn.sword.take.SwordTake)")
    files = sorted(folder.glob("*.npz"))
    if not files:
        raise SwordTakeError(f"{folder}: no .npz takes found")
    takes = []
    for f in files:
        t = load_npz(f)
        if t.kind != "defence":
            raise SwordTakeError(f"{f}: {'an' if t.kind[0] in 'aeiou' else 'a'} {t.kind} clip; training and evaluation use defence takes (a character "
                                 "defending against a tracked player): move it out of the folder")
        if not t.player_valid.any():
            raise SwordTakeError(f"{f}: the player's sword is never tracked, so the take gives no example")
        if takes and list(t.skeleton.names) != list(takes[0].skeleton.names):
            raise SwordTakeError(f"{f}: its skeleton ({len(t.skeleton)} joints) is not that of {files[0].name} "
                                 f"({len(takes[0].skeleton)} joints): one model animates one skeleton")
        takes.append(t)
    return takes
