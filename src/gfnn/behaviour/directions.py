"""Strike directions and the player-frame / character-frame convention (thesis §5.4.1, §5.5.1).

The gesture vocabulary of the sword fighting scenario (§5.4.1, lines 2922-2925) is eight
strike directions, Up, Up-right, Right, Down-right, Down, Down-left, Left, Up-left, plus
the special *No gesture* label (§5.4, Table 5-1).

Convention (ours; the thesis names the labels but never fixes their geometry):

* A label names the direction in which the blade **travels**, seen from the point of view of
  whoever performs the strike (its *own frame*): x to the performer's right, y up. "Left"
  is a strike from the performer's right side to their left side; "Down-left" goes from the
  performer's top-right to their bottom-left.
* Gesture recognition labels player strikes in the **player frame**; the animation module
  receives character strikes in the **character frame**.
* Player and character face each other, so the two frames differ by a half turn about the
  vertical axis: up/down are shared, left/right are swapped. :func:`to_character_frame` and
  :func:`to_player_frame` are therefore the same horizontal mirror, :func:`mirror`.

Counter attack (§5.5.1, lines 3491-3497): "if the player performed an attack from right to
left, the right side will have been left more open ..., and so the character would start a
strike from left to right (from its own point of view). Likewise, a player strike from the
top right to the bottom left would be countered with a strike from the top left to the
bottom right". With the convention above, the player's "Left" is countered by the
character's "Right" and "Down-left" by "Down-right": the counter label is ``mirror`` of the
player's label. Geometrically the counter retraces the player's own path through space (it
starts at the side the player has just left open), which is what "symmetric strike" means
here. See ``docs/behaviour.md`` and ``docs/images/behaviour_directions.png``.
"""

from __future__ import annotations

import numpy as np

#: Canonical ids of the eight strikes, clockwise from Up (own-frame angles 90, 45, 0, ...
#: degrees are listed in :data:`ANGLES_DEG`).
STRIKES: tuple[str, ...] = (
    "up",
    "up_right",
    "right",
    "down_right",
    "down",
    "down_left",
    "left",
    "up_left",
)
#: The "No gesture" label of the recogniser.
NO_GESTURE = "none"
#: All nine gesture classes of the sword fighting scenario (Table 5-1).
LABELS: tuple[str, ...] = (*STRIKES, NO_GESTURE)

#: Thesis spelling of each label.
DISPLAY: dict[str, str] = {
    "up": "Up",
    "up_right": "Up-right",
    "right": "Right",
    "down_right": "Down-right",
    "down": "Down",
    "down_left": "Down-left",
    "left": "Left",
    "up_left": "Up-left",
    "none": "No gesture",
}

#: Direction of blade travel in the performer's own frame (degrees, x right, y up).
ANGLES_DEG: dict[str, float] = {
    "right": 0.0,
    "up_right": 45.0,
    "up": 90.0,
    "up_left": 135.0,
    "left": 180.0,
    "down_left": 225.0,
    "down": 270.0,
    "down_right": 315.0,
}

#: Horizontal mirror: the label of the same spatial path seen from the opposite side.
MIRROR: dict[str, str] = {
    "up": "up",
    "down": "down",
    "left": "right",
    "right": "left",
    "up_left": "up_right",
    "up_right": "up_left",
    "down_left": "down_right",
    "down_right": "down_left",
    "none": "none",
}


def parse_direction(label: str) -> str:
    """Normalise a label spelling ("Up-right", "up right", "UP_RIGHT", "No gesture") to its id.

    Raises ``ValueError`` naming the accepted labels when ``label`` is not one of them.
    """
    if not isinstance(label, str):
        raise ValueError(f"direction label must be a string, got {label!r}")
    key = label.strip().lower().replace("-", "_").replace(" ", "_")
    if key in MIRROR:
        return key
    if key in ("no_gesture", "nogesture", "idle"):
        return NO_GESTURE
    compact = key.replace("_", "")
    for k in LABELS:
        if k.replace("_", "") == compact:
            return k
    raise ValueError(
        f"unknown direction label {label!r}; expected one of "
        + ", ".join(DISPLAY[k] for k in LABELS)
    )


def mirror(label: str) -> str:
    """Swap left and right (up/down unchanged). Involution; ``none`` maps to itself."""
    return MIRROR[parse_direction(label)]


def to_character_frame(player_label: str) -> str:
    """A player-frame label expressed in the character frame (the two face each other)."""
    return mirror(player_label)


def to_player_frame(character_label: str) -> str:
    """A character-frame label expressed in the player frame."""
    return mirror(character_label)


def counter_direction(player_label: str) -> str:
    """Character-frame strike that counters the player's strike ``player_label`` (§5.5.1)."""
    d = parse_direction(player_label)
    if d == NO_GESTURE:
        raise ValueError("cannot counter 'No gesture': it is not a strike")
    return MIRROR[d]


def direction_vector(label: str) -> np.ndarray:
    """Unit vector (x right, y up) of blade travel in the label's own frame, shape (2,)."""
    a = np.deg2rad(ANGLES_DEG[parse_direction(label)])
    return np.array([np.cos(a), np.sin(a)])


def random_strike(rng: np.random.Generator) -> str:
    """One of the eight strikes, uniformly (a proactive attack, §5.5.1)."""
    return STRIKES[int(rng.integers(len(STRIKES)))]
