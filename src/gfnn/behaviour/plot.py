"""The direction-convention picture of ``docs/behaviour.md`` (thesis §5.4.1, §5.5.1).

``python -m gfnn.behaviour.plot docs/images/behaviour_directions.png`` redraws it.
matplotlib is imported inside the function (it is not needed to run behaviours).
"""

from __future__ import annotations

import sys
from pathlib import Path

from gfnn.fsutil import save_figure
from gfnn.behaviour.directions import DISPLAY, STRIKES, counter_direction, direction_vector, to_player_frame

__all__ = ["draw_directions"]


def draw_directions(path: str | Path, example: str = "down_left") -> Path:
    """Three panels: the eight labels in the player frame, in the character frame, and the
    counter of ``example`` seen from behind the player (it retraces the player's path)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    counter = counter_direction(example)
    fig, axes = plt.subplots(1, 3, figsize=(13.5, 4.8))

    def strike(ax, label, color, lw=1.2, text=True, flip=False, alpha=1.0):
        v = direction_vector(label)
        if flip:  # draw a character-frame label as seen by the player
            v = v * [-1, 1]
        ax.annotate(
            "", xy=0.8 * v, xytext=-0.8 * v,
            arrowprops=dict(arrowstyle="-|>", color=color, lw=lw, alpha=alpha, mutation_scale=14),
        )
        if text:
            ax.text(*(1.08 * v), DISPLAY[label], ha="center", va="center", fontsize=8.5, color=color)

    def frame(ax, title, who_left, who_right, subtitle):
        ax.set_xlim(-1.45, 1.45)
        ax.set_ylim(-1.45, 1.55)
        ax.set_aspect("equal")
        ax.axis("off")
        ax.set_title(title, fontsize=11)
        ax.text(-1.4, -1.4, who_left, fontsize=8, ha="left", color="0.35")
        ax.text(1.4, -1.4, who_right, fontsize=8, ha="right", color="0.35")
        ax.text(0, 1.45, subtitle, fontsize=8, ha="center", color="0.35")

    a0, a1, a2 = axes
    frame(a0, "Player frame (gesture labels)", "player's left", "player's right",
          "seen by the player, x = player's right")
    frame(a1, "Character frame (animation requests)", "character's left", "character's right",
          "seen by the character, x = character's right")
    frame(a2, "Counter attack, seen by the player", "player's left = character's right",
          "player's right = character's left", "character faces the player")
    for lab in STRIKES:
        strike(a0, lab, "0.6", alpha=0.8)
        strike(a1, lab, "0.6", alpha=0.8)
    strike(a0, example, "tab:red", lw=3, text=False)
    strike(a1, counter, "tab:blue", lw=3, text=False)
    a0.text(0, -1.3, f"player strikes {DISPLAY[example]}", ha="center", color="tab:red", fontsize=9)
    a1.text(0, -1.3, f"counter = mirror: {DISPLAY[counter]}", ha="center", color="tab:blue", fontsize=9)
    # third panel: same space, both strikes; the counter starts where the player's started
    strike(a2, example, "tab:red", lw=5, text=False, alpha=0.35)
    strike(a2, counter, "tab:blue", lw=2, text=False, flip=True)
    start = -0.8 * direction_vector(example)
    a2.plot(*start, "o", color="k", ms=6)
    a2.text(start[0], start[1] + 0.12, "the opening: where the player's strike began",
            ha="center", fontsize=8)
    a2.text(0, -1.05, f"player {DISPLAY[example]} (red) opens the side it started from;",
            ha="center", fontsize=8.5)
    a2.text(0, -1.2, f"character {DISPLAY[counter]} (blue, = {DISPLAY[to_player_frame(counter)]} "
            "for the player) starts there", ha="center", fontsize=8.5)
    fig.suptitle("Strike labels name the direction the blade travels, in the performer's own frame; "
                 "the frames differ by a left/right mirror", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path, dpi=110, format="png")


if __name__ == "__main__":  # pragma: no cover
    draw_directions(sys.argv[1] if len(sys.argv) > 1 else "docs/images/behaviour_directions.png")
