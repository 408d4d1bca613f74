"""From the gesture recogniser's stream to behaviour events (thesis §5.5.2).

The recogniser emits one (label, progress) prediction per frame (§5.4). The planner wants
two events per strike: *Player attacking* when the strike is first recognised with
progress under 0.5, and *Player attacked* once it is recognised with progress at or over
0.5 ("we can simply take the midpoint of the gesture ... as the split point").
:class:`GestureEvents` does that split, once per gesture occurrence, for any vocabulary.

A gesture occurrence ends when the label changes (to another label or to No gesture) or
when progress falls back by more than ``restart_drop`` (the same strike performed twice in
a row). A strike first seen at progress >= split yields only the *attacked* event (the
thesis defines no *attacking* event for it).

``min_frames`` (ours; default 1, the thesis's direct reading) holds every event back until the
same label has been recognised on that many consecutive frames: a recogniser's one-frame
flickers in idle time then raise no event. The measured cost and benefit on the procedural
players are in docs/results/gesture.md (what the behaviour layer sees).
"""

from __future__ import annotations

from dataclasses import dataclass

from gfnn.behaviour.directions import NO_GESTURE, parse_direction
from gfnn.behaviour.engine import Event

__all__ = ["GestureEvents"]


@dataclass
class GestureEvents:
    """Stateful splitter: ``update(label, progress) -> list[Event]``.

    ``early``/``late`` are the event names (sword fighting: ``player_attacking`` and
    ``player_attacked``); the payload is ``{"direction": label, "progress": progress}``.
    ``directions=False`` keeps labels verbatim (non-strike vocabularies) under ``label``.
    """

    early: str = "player_attacking"
    late: str = "player_attacked"
    split: float = 0.5
    restart_drop: float = 0.3
    directions: bool = True
    min_frames: int = 1
    _label: str = NO_GESTURE
    _frames: int = 0
    _progress: float = 0.0
    _sent_early: bool = False
    _sent_late: bool = False

    def __post_init__(self) -> None:
        if int(self.min_frames) < 1:
            raise ValueError(f"GestureEvents.min_frames must be >= 1, got {self.min_frames}")

    def reset(self) -> None:
        self._label, self._progress = NO_GESTURE, 0.0
        self._frames = 0
        self._sent_early = self._sent_late = False

    def update(self, label: str, progress: float) -> list[Event]:
        lab = parse_direction(label) if self.directions else str(label)
        if lab in (NO_GESTURE, "No gesture"):
            self.reset()
            return []
        if lab != self._label or progress < self._progress - self.restart_drop:
            self._label = lab
            self._frames = 0
            self._sent_early = self._sent_late = False
        self._progress = float(progress)
        self._frames += 1
        if self._frames < self.min_frames:
            return []
        key = "direction" if self.directions else "label"
        payload = {key: lab, "progress": float(progress)}
        out: list[Event] = []
        if progress < self.split:
            if not self._sent_early and not self._sent_late:
                self._sent_early = True
                out.append(Event(self.early, payload))
        elif not self._sent_late:
            self._sent_late = True
            out.append(Event(self.late, payload))
        return out
