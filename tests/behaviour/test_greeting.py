"""The second, non-fighting machine: wave back at 50 % gesture progress (§5.4)."""

from __future__ import annotations

from gfnn.behaviour import Behaviour, Event, Expression, GestureEvents
from gfnn.behaviour.simulate import simulate_random


def _gesture(label, progress):
    return Event("gesture", {"label": label, "progress": progress})


def test_waves_back_at_half_progress_not_before(greeting):
    b = Behaviour(greeting, seed=0)
    b.tick(0.1)
    assert b.state == "Idle"
    for prog in (0.1, 0.3, 0.49):
        b.tick(1 / 90, [_gesture("hello", prog)])
        assert b.state == "Idle"
    outs = b.tick(1 / 90, [_gesture("hello", 0.5)])
    assert b.state == "WavingBack"
    (wave,) = [o for o in outs if isinstance(o, Expression)]
    assert wave.data == {"type": "wave", "hand": "right", "count": 1}
    b.tick(1.0, ["animation_done"])
    b.tick(1 / 90, [_gesture("hello", 0.7)])
    assert b.state == "WavingBack" and b.variables["waves"] == 2


def test_other_gestures_and_shy_preset(greeting):
    b = Behaviour(greeting, seed=0)
    b.tick(0.1, [_gesture("go_left", 0.9)])
    assert b.state == "Idle"
    b.tick(0.1, [_gesture("come_here", 0.6)])
    assert b.state == "Approaching"
    shy = Behaviour(greeting, preset="shy", seed=0)
    shy.tick(0.1, [_gesture("hello", 0.6)])
    assert shy.state == "Idle"  # reacts only at 80 %
    shy.tick(0.1, [_gesture("hello", 0.85)])
    assert shy.state == "WavingBack"


def test_gets_bored_on_a_uniform_timer(greeting):
    b = Behaviour(greeting, seed=4)
    b.tick(0.01)
    outs = []
    while b.state == "Idle":
        outs += b.tick(0.1)
    entry = [o for o in outs if getattr(o, "target", None) == "LookingAround"][0]
    assert 4.0 <= entry.time <= 8.0 + 0.01
    look = [o for o in outs if isinstance(o, Expression)][0]
    assert look.data["type"] == "look_around" and look.data["side"] in ("left", "right")
    b.tick(entry.time + 1.49 - b.time)  # `after = 1.5` counts from the exact entry time
    assert b.state == "LookingAround"
    b.tick(0.02)
    assert b.state == "Idle"


def test_random_stream_runs(greeting):
    s, _ = simulate_random(greeting, 300.0, seed=0, event_rate=0.5)
    assert s["transitions"]["Idle->WavingBack"] > 0 and s["transitions"]["Idle->LookingAround"] > 0


def test_gesture_events_split_at_half_progress():
    g = GestureEvents()
    stream = [("No gesture", 0.0), ("Down-left", 0.05), ("Down-left", 0.3), ("Down-left", 0.55),
              ("Down-left", 0.9), ("No gesture", 0.0), ("up", 0.7), ("up", 0.1), ("up", 0.6)]
    out = [(e.name, e.payload["direction"]) for lab, p in stream for e in g.update(lab, p)]
    assert out == [
        ("player_attacking", "down_left"),
        ("player_attacked", "down_left"),
        ("player_attacked", "up"),  # first seen past the midpoint: only the late event
        ("player_attacking", "up"),  # progress fell back: a new strike
        ("player_attacked", "up"),
    ]


def test_gesture_events_drive_the_greeting_machine(greeting):
    g = GestureEvents(early="gesture", late="gesture", directions=False)
    b = Behaviour(greeting, seed=0)
    states = []
    for k in range(60):  # a 60-frame Hello at 90 Hz
        b.tick(1 / 90, g.update("hello", k / 59))
        states.append(b.state)
    first = states.index("WavingBack")
    assert 29 <= first <= 31


def test_gesture_events_min_frames_ignores_flickers():
    import pytest

    g = GestureEvents(min_frames=3)
    stream = [("up", 0.1), ("No gesture", 0.0), ("left", 0.2), ("left", 0.6), ("No gesture", 0.0),
              ("down", 0.1), ("down", 0.2), ("down", 0.3), ("down", 0.6)]
    out = [(e.name, e.payload["direction"]) for lab, p in stream for e in g.update(lab, p)]
    assert out == [("player_attacking", "down"), ("player_attacked", "down")]  # flickers of 1-2 frames: nothing
    plain = GestureEvents()
    assert [e.name for lab, p in stream for e in plain.update(lab, p)].count("player_attacking") == 3
    with pytest.raises(ValueError):
        GestureEvents(min_frames=0)
