"""Behaviour planning: data-defined, tick-driven state machines (thesis §5.5).

The semantic level of the interaction framework (§5.2): it sees only labels and events and
asks the animation module for *expressions*; it imports no torch and no model.

    >>> from gfnn.behaviour import Behaviour, load_machine
    >>> b = Behaviour(load_machine("sword_fighting"), preset="D", seed=0)
    >>> out = b.tick(1 / 90, ["is_close"])
    >>> b.state
    'Defending'

Modules: :mod:`~gfnn.behaviour.machine` (schema, loading, validation),
:mod:`~gfnn.behaviour.engine` (runtime), :mod:`~gfnn.behaviour.directions` (strike labels
and the player/character frame mirror), :mod:`~gfnn.behaviour.events` (gesture stream to
events, §5.5.2), :mod:`~gfnn.behaviour.diagram` (Mermaid/DOT),
:mod:`~gfnn.behaviour.simulate` (random event streams and rates).
"""

from __future__ import annotations

from gfnn.behaviour.directions import (
    LABELS,
    NO_GESTURE,
    STRIKES,
    counter_direction,
    mirror,
    parse_direction,
    to_character_frame,
    to_player_frame,
)
from gfnn.behaviour.engine import Behaviour, BehaviourError, Event, Expression, TraceEntry
from gfnn.behaviour.events import GestureEvents
from gfnn.behaviour.machine import (
    Machine,
    MachineError,
    MachineWarning,
    builtin_machines,
    load_machine,
    machine_from_dict,
)

__all__ = [
    "Behaviour",
    "BehaviourError",
    "Event",
    "Expression",
    "GestureEvents",
    "LABELS",
    "Machine",
    "MachineError",
    "MachineWarning",
    "NO_GESTURE",
    "STRIKES",
    "TraceEntry",
    "builtin_machines",
    "counter_direction",
    "load_machine",
    "machine_from_dict",
    "mirror",
    "parse_direction",
    "to_character_frame",
    "to_player_frame",
]
