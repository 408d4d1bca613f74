"""The interaction runtime: where the physical and semantic levels meet (thesis §5.2, fig. 5-1).

Gesture recognition (:mod:`gfnn.gesture`) and sword animation (:mod:`gfnn.sword`) never
import each other; the behaviour planner (:mod:`gfnn.behaviour`) sees only labels and events.
This package joins them in one headless loop: :mod:`~gfnn.interaction.bots` (scripted VR
players), :mod:`~gfnn.interaction.fight` (the 90 Hz loop, conditions C, A, D of §5.7, the
outcome geometry) and :mod:`~gfnn.interaction.cli` (``gfnn fight``). Nothing in the library
imports this package.
"""

from gfnn.interaction.bots import BOTS, Bot, BotStream, BotStrike, make_bot
from gfnn.interaction.fight import CONDITIONS, FightConfig, FightResult, run_fight, simulate_fight

__all__ = ["BOTS", "Bot", "BotStream", "BotStrike", "CONDITIONS", "FightConfig", "FightResult", "make_bot",
           "run_fight", "simulate_fight"]
