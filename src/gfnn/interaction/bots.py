"""Scripted VR players for headless fights (the player side of thesis §5.7's scenario).

A *bot* is a named variation of the simulated VR player of :mod:`gfnn.gesture.procedural`
(:class:`~gfnn.gesture.procedural.StrikeGeneratorConfig`: tempo, strike rate through the gaps
between strikes and combos, idle distractors such as feints). :func:`make_bot` draws one
player and one take from a seed and returns the same motion in the two frames the framework
needs:

* the **tracked stream** (head, left hand, right hand at 90 Hz in the scene frame, NaN where
  tracking dropped out): what the gesture recogniser reads (§5.4);
* the **player's sword in the character frame** (:func:`gfnn.sword.procedural.player_sword_track`:
  the player's body frame put at distance ``D`` in front of the character, facing it), at
  90 Hz for the outcome geometry and at 30 fps (every third sample) for the animation model;
* the **ground-truth strikes** (player-frame label, wind-up start, cut start, cut end,
  recovery end, in seconds) that measure the recogniser and the outcomes.

Bots are **scripted**: the whole take is generated before the fight and does not react to
the character (it neither parries the character's attacks nor is its blade stopped by a block).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from gfnn.behaviour.directions import STRIKES
from gfnn.gesture.procedural import StrikeGeneratorConfig, generate_take_with_truth
from gfnn.gesture.recording import Recording
from gfnn.sword.procedural import PlayerSwordTrack, player_sword_track

__all__ = ["Bot", "BOTS", "BotStrike", "BotStream", "make_bot", "bot_names"]


@dataclass(frozen=True)
class Bot:
    """A named scripted player: its generator config and its sword length range."""

    name: str
    description: str
    config: StrikeGeneratorConfig = field(default_factory=StrikeGeneratorConfig)
    sword_cm: tuple[float, float] = (85.0, 100.0)


_BASE = StrikeGeneratorConfig()

#: The named bots. ``steady`` is the recogniser's own player distribution (default config).
BOTS: dict[str, Bot] = {
    b.name: b for b in (
        Bot("steady", "the default simulated player: moderate strike rate (gaps 0.4-2.5 s), "
                      "some idle distractors", _BASE),
        Bot("aggressive", "fast and frequent strikes: speed x1.1-1.35, gaps 0.15-0.9 s, "
                          "35% combos, frequent lunges, few distractors",
            dataclasses.replace(_BASE, speed=(1.1, 1.35), gap_s=(0.15, 0.9), combo_prob=0.35,
                                lunge_prob=0.4, distractor_prob=0.25)),
        Bot("cautious", "rare, slow strikes (gaps 2.5-5 s) and many idle distractors "
                        "(feints, guard adjustments, lowering the sword)",
            dataclasses.replace(_BASE, speed=(0.8, 1.0), gap_s=(2.5, 5.0), combo_prob=0.0,
                                lunge_prob=0.1, distractor_prob=0.95, feint_weight=0.45)),
        Bot("feinter", "moderate strike rate (gaps 0.8-2.5 s), nearly every idle slot a deep "
                       "feint toward a chamber position without a cut",
            dataclasses.replace(_BASE, gap_s=(0.8, 2.5), distractor_prob=1.0, feint_weight=0.85,
                                adjust_weight=0.1, lower_weight=0.05, feint_cm=(15.0, 28.0),
                                feint_cock=(0.4, 0.8))),
    )
}


def bot_names() -> list[str]:
    return list(BOTS)


@dataclass(frozen=True)
class BotStrike:
    """One performed strike: ``label`` in the player's own frame; times in seconds."""

    label: str
    windup_s: float
    cut_s: float
    end_s: float
    recovery_end_s: float

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass
class BotStream:
    """One scripted player for one fight (see the module docstring)."""

    bot: Bot
    seed: int
    seconds: float
    recording: Recording            # 90 Hz, scene frame (labels/progress: the ground truth)
    sword: PlayerSwordTrack         # 90 Hz, character frame (hilt, tip, head, valid)
    strikes: list[BotStrike]
    distance_cm: float
    sword_cm: float
    height_cm: float

    @property
    def fps(self) -> float:
        return float(self.recording.fps)

    @property
    def frames(self) -> int:
        return len(self.recording)

    def sword_30fps(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(hilt, tip, valid)`` at 30 fps (every third 90 Hz sample: the same instants)."""
        k = int(round(self.fps / 30.0))
        return self.sword.hilt[::k], self.sword.tip[::k], self.sword.valid[::k]

    def summary(self) -> dict:
        return {"name": self.bot.name, "seed": self.seed, "scripted": True,
                "distance_cm": round(self.distance_cm, 2), "sword_cm": round(self.sword_cm, 2),
                "height_cm": round(self.height_cm, 2), "strikes": len(self.strikes),
                "strikes_per_s": round(len(self.strikes) / self.seconds, 4),
                "distractors": len(self.recording.meta.get("distractors", [])),
                "dropouts": len(self.recording.meta.get("dropouts", [])),
                "dropout_frames": int((~self.recording.valid).sum())}


def make_bot(name: str, seed: int, seconds: float, *, distance_cm: tuple[float, float] | float = (130.0, 160.0),
             dropout_rate: float | None = None, config: StrikeGeneratorConfig | None = None) -> BotStream:
    """Draw bot ``name``'s player and take from ``seed`` (deterministic).

    ``distance_cm``: the player's distance to the character (a range to draw from, or a
    value; the thesis's "Is close" reached). ``dropout_rate`` overrides the config's tracking
    dropouts (NaN runs per device per second). ``config`` replaces the bot's generator config.
    Raises ``ValueError`` naming the bots for an unknown name.
    """
    if name not in BOTS:
        raise ValueError(f"unknown bot {name!r}; choose one of: {', '.join(BOTS)}")
    if not seconds > 0:
        raise ValueError(f"seconds must be positive, got {seconds}")
    bot = BOTS[name]
    cfg = bot.config if config is None else config
    if dropout_rate is not None:
        cfg = dataclasses.replace(cfg, dropout_rate=float(dropout_rate))
    rng = np.random.default_rng([int(seed), 0xB07])
    rec, truth = generate_take_with_truth(rng, float(seconds), cfg, name=f"bot_{name}")
    if isinstance(distance_cm, (tuple, list)):
        D = float(rng.uniform(distance_cm[0], distance_cm[1]))
    else:
        D = float(distance_cm)
    L = float(rng.uniform(*bot.sword_cm))
    sword = player_sword_track(rec, truth, D, L, rec.fps, frames=len(rec))
    fps = float(rec.fps)
    strikes = [BotStrike(s["label"], s["motion_start"] / fps, s["cut_start"] / fps, s["cut_end"] / fps,
                         s["recovery_end"] / fps)
               for s in rec.meta["strikes"] if s["cut_end"] < len(rec)]
    assert all(s.label in STRIKES for s in strikes)
    return BotStream(bot, int(seed), float(seconds), rec, sword, strikes, D, L,
                     float(rec.meta["player"]["height_cm"]))
