"""Strike labels and the player/character frame mirror (§5.4.1, §5.5.1)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gfnn.behaviour import directions as D


def test_vocabulary_is_eight_strikes_plus_no_gesture():
    assert len(D.STRIKES) == 8 and len(set(D.STRIKES)) == 8
    assert D.LABELS[-1] == D.NO_GESTURE and len(D.LABELS) == 9
    assert [D.DISPLAY[k] for k in D.STRIKES] == [
        "Up", "Up-right", "Right", "Down-right", "Down", "Down-left", "Left", "Up-left"
    ]


def test_thesis_counter_examples():
    # "an attack from right to left ... the character would start a strike from left to right"
    assert D.counter_direction("Left") == "right"
    # "top right to the bottom left would be countered with ... top left to the bottom right"
    assert D.counter_direction("Down-left") == "down_right"
    assert D.counter_direction("Up") == "up" and D.counter_direction("Down") == "down"
    with pytest.raises(ValueError):
        D.counter_direction("No gesture")


@pytest.mark.parametrize("spelling", ["Up-right", "up right", "UP_RIGHT", "upright", "up_right"])
def test_parse_spellings(spelling):
    assert D.parse_direction(spelling) == "up_right"


def test_parse_rejects_unknown():
    with pytest.raises(ValueError, match="Up-left"):
        D.parse_direction("sideways")


@settings(max_examples=30, deadline=None)
@given(st.sampled_from(D.LABELS))
def test_mirror_is_an_involution_and_flips_x(label):
    assert D.mirror(D.mirror(label)) == label
    assert D.to_player_frame(D.to_character_frame(label)) == label
    if label != D.NO_GESTURE:
        v, w = D.direction_vector(label), D.direction_vector(D.mirror(label))
        np.testing.assert_allclose(w, [-v[0], v[1]], atol=1e-12)


def test_counter_retraces_the_players_path_in_space():
    """The counter starts where the player's strike started: in a shared frame (the
    player's), the character's strike vector equals the player's."""
    for lab in D.STRIKES:
        char = D.counter_direction(lab)
        in_player_frame = D.to_player_frame(char)
        np.testing.assert_allclose(D.direction_vector(in_player_frame), D.direction_vector(lab))


def test_random_strike_uniform():
    rng = np.random.default_rng(0)
    draws = [D.random_strike(rng) for _ in range(8000)]
    counts = np.array([draws.count(k) for k in D.STRIKES])
    # each count ~ Binomial(8000, 1/8): sd ~ 29.6; 5 sd tolerance
    assert np.all(np.abs(counts - 1000) < 150), counts


def test_direction_picture_draws(tmp_path):
    from gfnn.behaviour.plot import draw_directions

    p = draw_directions(tmp_path / "d.png")
    assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 20_000
