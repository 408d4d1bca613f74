"""The live fight without a socket: LiveFight == the benchmark's fight, the human player's
frames, the protocol's validation (gfnn.interaction.live, gfnn.web.protocol)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gfnn.interaction.cli import DEFAULT_GESTURE, DEFAULT_SWORD
from gfnn.interaction.fight import FightConfig, simulate_fight
from gfnn.interaction.live import HumanPlayer, LiveFight, scene_offset, scripted_person
from gfnn.interaction.session import load_models
from gfnn.motion import quat as Q
from gfnn.web.protocol import (MAX_MESSAGE_BYTES, ProtocolError, RateLimiter, parse_message, parse_start,
                               parse_track)

BOTS = ("steady", "aggressive", "cautious", "feinter")


@pytest.fixture(scope="module")
def models():
    return load_models(DEFAULT_GESTURE, DEFAULT_SWORD)


def _strip(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in ("timings", "live")}


@pytest.mark.parametrize("cond,bot,seed", [("D", "aggressive", 1), ("C", "steady", 2)])
def test_live_bot_fight_is_the_benchmark_fight(models, cond, bot, seed):
    """A bot played tick by tick through LiveFight gives the JSON of `gfnn fight`."""
    cfg = FightConfig(condition=cond, bot=bot, seconds=8.0, seed=seed)
    ref = simulate_fight(cfg, *models).summary
    live = LiveFight(cfg, *models)
    frames = [m for m in (live.tick() for _ in range(live.total_ticks)) if m is not None]
    assert live.finished and len(frames) == live.total_ticks // 3 + (live.total_ticks % 3 > 0)
    out = live.summary("time")
    assert json.loads(json.dumps(_strip(out))) == json.loads(json.dumps(_strip(ref)))
    assert out["live"]["score"]["attacks"] == ref["character_attacks"]
    # frames: the scene frame is the character frame shifted by (0, 0, -D)
    f = frames[-1]
    assert len(f["character"]) == 25 and f["type"] == "frame"
    D = live.distance_cm
    assert abs(np.mean([p[2] for p in f["character"]]) + D) < 40.0     # the character stands at z = -D
    json.dumps(f, allow_nan=False)                                     # plain JSON, no NaN


def _sword_pose(hilt_scene, blade_dir):
    """A hand quaternion whose local +z runs along ``blade_dir`` (back +y)."""
    z = blade_dir / np.linalg.norm(blade_dir)
    y = np.array([0.0, 1.0, 0.0]) - z[1] * z
    y /= np.linalg.norm(y)
    x = np.cross(y, z)
    return np.asarray(hilt_scene, float), Q.q_from_matrix(np.stack([x, y, z], -1))


@settings(max_examples=40, deadline=None)
@given(st.floats(-80, 80), st.floats(60, 200), st.floats(-60, 40), st.floats(-1, 1), st.floats(-0.5, 1),
       st.floats(-1, -0.1), st.floats(130, 160), st.sampled_from(["right", "left"]))
def test_human_sword_in_character_frame(x, y, z, dx, dy, dz, D, hand):
    """The top hand's +z, sword_cm long, shifted by (0, 0, D): the sword of the character frame."""
    p, q = _sword_pose([x, y, z], np.array([dx, dy, dz]))
    pl = HumanPlayer(hand, sword_cm=90.0, distance_cm=D)
    pos = np.zeros((3, 3))
    rot = np.tile([0.0, 0.0, 0.0, 1.0], (3, 1))
    top = 2 if hand == "right" else 1
    pos[top], rot[top] = p, q
    pos[0] = [0.0, 165.0, 0.0]
    pl.update(pos, rot, np.ones(3, bool), t=10.0)
    _, _, valid, hilt, tip, sv, head = pl.sample(10.01)
    assert sv and valid.all()
    np.testing.assert_allclose(hilt, p + [0, 0, D], atol=1e-9)
    d = np.array([dx, dy, dz]) / np.linalg.norm([dx, dy, dz])
    np.testing.assert_allclose(tip, hilt + 90.0 * d, atol=1e-6)
    np.testing.assert_allclose(head, [0.0, 165.0, D])
    # a stale sample is untracked
    _, _, valid, hilt, _, sv, _ = pl.sample(10.5)
    assert not sv and not valid.any() and np.isnan(hilt).all()


def test_human_samples_resampled_to_ticks():
    """A 60 Hz client with timestamps, samples arriving in bursts: every 90 Hz tick gets
    the devices interpolated at its own time (exact for linear motion); past the newest
    sample it is held; out-of-order samples are dropped; a silent client goes stale."""
    pl = HumanPlayer("right", distance_cm=100.0, delay_s=0.02)
    rot = np.tile([0.0, 0.0, 0.0, 1.0], (3, 1))
    speed = 300.0                                   # cm/s along x

    def put(tc, arrival):
        pos = np.zeros((3, 3))
        pos[:, 0] = speed * (tc - 1000.0)
        pl.update(pos, rot, np.ones(3, bool), arrival, t_client=tc)

    # client clock starts at 1000 s; three samples arrive together, 50 ms late
    for i in range(3):
        put(1000.0 + i / 60, arrival=5.05)
    for i in range(3, 30):
        put(1000.0 + i / 60, arrival=5.0 + i / 60 + 0.004)     # then a steady 4 ms transit
    # the offset is the fastest transit: the ticks run on the server's clock
    for k in range(20, 45):                                    # up to the newest sample
        now = 5.0 + 0.004 + k / 90
        x = pl.sample(now)[0][2, 0]
        assert abs(x - speed * (k / 90 - 0.02)) < 1e-6, k
    assert pl.held_ticks == 0 and pl.stale_ticks == 0
    now = 5.004 + 29 / 60 + 0.1                                # past the newest sample: held
    assert abs(pl.sample(now)[0][2, 0] - speed * 29 / 60) < 1e-6 and pl.held_ticks == 1
    put(1000.0 + 10 / 60, arrival=6.0)                         # out of order: dropped
    assert pl.out_of_order == 1 and len(pl._buf) == 30
    assert not pl.sample(5.004 + 29 / 60 + 0.3)[5]             # stale: untracked
    # the buffer is bounded
    p3 = HumanPlayer("right", history=16)
    for i in range(100):
        p3.update(np.zeros((3, 3)), rot, np.ones(3, bool), i / 90)
    assert len(p3._buf) == 16 and p3.samples == 100
    # without client timestamps the arrival time is the sample's time
    p2 = HumanPlayer("right")
    p2.update(np.ones((3, 3)), rot, np.ones(3, bool), 1.0)
    p2.update(3 * np.ones((3, 3)), rot, np.ones(3, bool), 2.0)
    assert p2.sample(1.5)[0][0, 0] == 2.0



@pytest.mark.parametrize("drift_ppm", [-100.0, 0.0, 100.0])
def test_a_drifting_client_clock_is_followed(drift_ppm):
    """20 minutes of 90 Hz samples from a headset whose clock runs 100 ppm slow (or fast)
    against the server's, 5-25 ms transit: the ticks keep interpolating between samples
    (a minimum offset that never rises fell behind after ~5 minutes and then held the newest
    sample at every tick, a frozen hand to the recogniser)."""
    rng = np.random.default_rng(0)
    rot = np.tile([0.0, 0.0, 0.0, 1.0], (3, 1))
    pl = HumanPlayer("right", delay_s=0.03)
    n = 90 * 60 * 20
    send = np.arange(n) / 90.0
    arrive = send + 0.005 + 0.02 * rng.random(n)
    client = 50.0 + send * (1.0 - drift_ppm * 1e-6)
    held = []
    for i in range(n):
        pl.update(np.full((3, 3), float(i)), rot, np.ones(3, bool), arrive[i], client[i])
        if i % 90 == 0 and i > 90:
            before = pl.held_ticks
            pl.sample(arrive[i])
            held.append(pl.held_ticks - before)
    assert sum(held[-300:]) == 0, f"held {sum(held[-300:])} of the last 300 ticks"


def test_human_fight_frames_and_summary(models):
    """A person standing in guard, then a cut, then lost tracking: frames never carry NaN,
    the echoed sword is null while untracked, the summary counts the stale ticks, and the
    animator neither rejects a frame nor shows a NaN pose."""
    cfg = FightConfig(condition="D", seconds=4.0, seed=3)
    pl = HumanPlayer("right", distance_cm=145.0)
    live = LiveFight(cfg, *models, player=pl)
    assert live.ready_message()["character_origin"] == [0.0, 0.0, -145.0]
    frames = []
    for k in range(live.total_ticks):
        t = k / 90.0
        a = min(max((t - 1.0) / 0.4, 0.0), 1.0)                 # a diagonal cut from 1.0 s to 1.4 s
        hand = np.array([25.0 - 50 * a, 150.0 - 50 * a, -40.0])
        blade = np.array([0.3 - 0.9 * a, 1.0 - 1.4 * a, -0.6])
        p, q = _sword_pose(hand, blade)
        pos = np.array([[0.0, 165.0, 0.0], p - [0, 0, 10], p])
        rot = np.stack([[0, 0, 0, 1.0], q, q])
        if t < 3.0:                                            # tracking lost for the last second
            pl.update(pos, rot, np.ones(3, bool), t)
        m = live.tick(now=t)
        if m is not None:
            frames.append(m)
    assert len(frames) == 120
    text = json.dumps(frames, allow_nan=False)
    assert "NaN" not in text
    tracked = [f for f in frames if f["t"] < 2.9]
    lost = [f for f in frames if f["t"] > 3.4]
    assert all(f["player"]["hilt"] is not None for f in tracked)
    assert all(f["player"]["hilt"] is None and f["player"]["tip"] is None for f in lost)
    assert all(isinstance(f["state"], str) for f in frames)
    assert any(f["anim"].startswith("defence") for f in frames)
    s = live.summary("time")
    assert s["player"] == "human" and s["seconds"] == 4.0
    assert scene_offset(145.0).tolist() == [0.0, 0.0, 145.0]
    assert 60 <= s["robustness"]["stale_ticks"] <= 70     # 90 ticks lost, minus 0.25 s of grace
    assert s["robustness"]["nan_poses"] == 0 and s["robustness"]["animator_rejected_frames"] == 0
    assert s["robustness"]["held_ticks"] >= s["robustness"]["stale_ticks"] and s["robustness"]["out_of_order_samples"] == 0
    assert set(s["score"]) == {"strikes", "blocks", "hits_taken", "attacks", "hits_landed"}


def test_scripted_person_is_recognised_as_the_bot(models):
    """A bot's take sent as a person's devices (scene frame of docs/live.md, hand convention
    +z along the blade) raises the gesture events of the bot's offline fight, up to the
    player's steps (removed here, kept there): the live input path feeds the recogniser what
    it was trained on (hand rotations left out of the turn recognise other directions)."""
    cfg = FightConfig(condition="D", bot="steady", seconds=20.0, seed=0)
    ref = simulate_fight(cfg, *models).summary
    pos, rot, valid, hand, height = scripted_person("steady", 0, 20.0)
    pl = HumanPlayer(hand, distance_cm=145.0, height_cm=height)
    live = LiveFight(cfg, *models, player=pl)
    for k in range(live.total_ticks):
        pl.update(pos[k], rot[k], valid[k], k / 90.0)
        live.tick(now=k / 90.0)
    out = live.summary()
    for key in ("player_attacking", "player_attacked"):
        assert abs(out["gesture_events"][key] - ref["gesture_events"][key]) <= 1
    assert ref["gesture_events"]["player_attacking"] >= 5
    # the directions: the recognised ones of the offline fight
    offline = {}
    for r in ref["strikes"]:
        for d in r["recognised_labels"]:
            offline[d] = offline.get(d, 0) + 1
    live_dirs = out["strike_directions"]
    common = sum(min(live_dirs.get(d, 0), offline.get(d, 0)) for d in set(live_dirs) | set(offline))
    assert common >= 0.8 * sum(live_dirs.values())
    assert out["gesture_events"]["player_attacking"] <= out["score"]["strikes"] <= sum(out["gesture_events"].values())
    # the online score sees the fight: blocks happen, and fewer than two contacts per strike
    assert 0 < out["score"]["blocks"] <= 2 * ref["player_strikes_performed"]
    assert out["score"]["attacks"] > 0 and out["robustness"]["nan_poses"] == 0


def test_long_human_session_keeps_one_frame(models):
    live = LiveFight(FightConfig(condition="A", seconds=2.0), *models, player=HumanPlayer())
    for k in range(live.total_ticks):
        live.tick(now=k / 90.0)                     # no sample at all: untracked throughout
    assert len(live.session.pos30) == 1 and live.session.frames == 60
    assert abs(sum(live.session.mode_seconds.values()) - 2.0) < 1e-9


# ---------------------------------------------------------------------------- protocol

def test_parse_message_errors():
    with pytest.raises(ProtocolError, match="JSON"):
        parse_message("{not json")
    with pytest.raises(ProtocolError, match="object"):
        parse_message("[1, 2]")
    with pytest.raises(ProtocolError, match='missing "type"'):
        parse_message('{"kind": "start"}')
    with pytest.raises(ProtocolError, match='"type" must be a string'):   # not "missing"
        parse_message('{"type": 3}')
    with pytest.raises(ProtocolError, match="unknown type"):
        parse_message('{"type": "jump"}')
    with pytest.raises(ProtocolError, match="longer"):
        parse_message(json.dumps({"type": "track", "pad": "x" * MAX_MESSAGE_BYTES}))
    with pytest.raises(ProtocolError, match="binary"):
        parse_message(b'{"type": "stop"}')
    assert parse_message('{"type": "stop", "extra": 1}')["type"] == "stop"


def test_parse_start_validates_every_field():
    s = parse_start({"type": "start"}, BOTS)
    assert (s.player, s.condition, s.bot, s.seed, s.seconds, s.hand, s.height_cm) == \
        ("human", "A", "steady", 0, 120.0, "right", 175.0)
    s = parse_start({"player": "bot", "condition": "d", "bot": "feinter", "seed": 7, "seconds": 30}, BOTS)
    assert (s.player, s.condition, s.bot, s.seed, s.seconds) == ("bot", "D", "feinter", 7, 30.0)
    for bad, field in [({"condition": "B"}, "condition"), ({"bot": "ninja"}, "bot"), ({"seed": -1}, "seed"),
                       ({"seed": 1.5}, "seed"), ({"seed": True}, "seed"), ({"seconds": 0}, "seconds"),
                       ({"seconds": float("nan")}, "seconds"), ({"player": "bot", "seconds": 601}, "seconds"),
                       ({"hand": "both"}, "hand"), ({"height_cm": 300}, "height_cm"), ({"player": 3}, "player")]:
        with pytest.raises(ProtocolError, match=f"start.{field}"):
            parse_start({"type": "start", **bad}, BOTS)


def test_parse_track_marks_bad_devices_untracked():
    q = [0.0, 0.0, 0.0, 1.0]
    s = parse_track({"head": [0, 165, 0, *q], "left": None, "right": [10, 120, -30, 0, 0.7071, 0, 0.7071]})
    assert s.valid.tolist() == [True, False, True] and s.rejected == 0
    np.testing.assert_allclose(np.linalg.norm(s.rotations, axis=-1), 1.0)
    s = parse_track({"head": [0, 165, 0, 0, 0, 0, 2.0],            # not a unit quaternion
                     "left": [float("nan"), 0, 0, *q],            # NaN
                     "right": [5000, 0, 0, *q]})                  # beyond 10 m
    assert not s.valid.any() and s.rejected == 3
    assert parse_track({"head": [0, 165, 0, 0, 0, 0, 1.05]}).valid[0]   # within the 0.1 tolerance
    for bad in ({"head": [1, 2, 3]}, {"head": "up"}, {"right": [0, 0, 0, "a", 0, 0, 1]},
                {"left": [0, 0, 0, 0, 0, 0, True]}, {}, {"t": 1.0}, {"hands": [0, 0, 0, *q]}):
        with pytest.raises(ProtocolError, match="track"):
            parse_track(bad)
    assert not parse_track({"head": None, "left": None, "right": None}).valid.any()   # all untracked: fine


def test_parse_track_rejects_huge_numbers_without_overflow_warnings():
    """A 1e308 position or quaternion component is a rejected device, not a numpy overflow
    warning in the server's log for every message."""
    import warnings

    q = [0.0, 0.0, 0.0, 1.0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s = parse_track({"head": [1e308, 1e308, 0, *q], "left": [0, 100, 0, 1e308, 0, 0, 1],
                         "right": [-1e308, 0, 0, *q]})
    assert not s.valid.any() and s.rejected == 3


def test_rate_limiter():
    r = RateLimiter(10)
    assert sum(r.allow(0.0) for _ in range(25)) == 10 and r.dropped == 15
    assert sum(r.allow(0.5) for _ in range(10)) == 5                 # refilled at 10/s
    assert not math.isnan(r.tokens)
