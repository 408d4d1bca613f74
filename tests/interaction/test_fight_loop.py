"""The headless fight loop (gfnn.interaction.fight): contract, determinism, conditions,
blends, robustness."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gfnn.behaviour import load_machine
from gfnn.interaction.bots import BOTS, make_bot
from gfnn.interaction.fight import FightConfig, simulate_fight
from gfnn.motion import quat as Q

SPEC_KEYS = ("player_strikes", "blocked_fraction", "character_attacks", "hits_taken", "hits_landed")
SECONDS = 8.0


def _strip(summary: dict) -> str:
    return json.dumps({k: v for k, v in summary.items() if k != "timings"}, sort_keys=True)


@pytest.fixture(scope="module")
def fight_a(fight_models):
    g, s = fight_models
    return simulate_fight(FightConfig(condition="A", bot="aggressive", seconds=SECONDS, seed=0), g, s)


@pytest.fixture(scope="module")
def fight_d(fight_models):
    g, s = fight_models
    return simulate_fight(FightConfig(condition="D", bot="aggressive", seconds=SECONDS, seed=0), g, s)


@pytest.fixture(scope="module")
def fight_c():
    cfg = FightConfig(condition="C", bot="aggressive", seconds=SECONDS, seed=0, control_block_takes=1,
                      control_block_take_s=20.0)
    return simulate_fight(cfg, None, None)


def _check_counts(s: dict) -> None:
    for k in SPEC_KEYS:
        assert k in s
    for k in ("player_strikes", "character_attacks", "hits_taken", "hits_landed", "player_strikes_performed",
              "player_strikes_recognised_any_direction", "player_strikes_threatening"):
        assert isinstance(s[k], int) and s[k] >= 0, k
    assert s["player_strikes"] <= s["player_strikes_recognised_any_direction"] <= s["player_strikes_performed"]
    th = s["threatening_outcomes"]
    assert th["blocked"] + th["hit"] <= s["player_strikes_threatening"] <= s["player_strikes_performed"]
    assert s["hits_taken"] == s["player_strike_outcomes"]["hit"]
    assert sum(s["player_strike_outcomes"].values()) == s["player_strikes_performed"]
    if th["blocked"] + th["hit"]:
        assert s["blocked_fraction"] == pytest.approx(th["blocked"] / (th["blocked"] + th["hit"]))
    else:
        assert s["blocked_fraction"] is None
    assert s["hits_landed"] <= s["character_attacks"] == sum(s["character_attacks_by_reason"].values())
    assert s["player_strikes"] == sum(r["recognised"] for r in s["strikes"])
    # the performed strikes are the bot's ground truth (those whose cut ends within the fight)
    assert s["player_strikes_performed"] <= s["bot_info"]["strikes"]
    json.dumps(s)  # strict JSON


def test_spec_keys_and_consistent_counts(fight_a, fight_d, fight_c):
    for r in (fight_a, fight_d, fight_c):
        _check_counts(r.summary)
        assert r.summary["player_strikes_performed"] > 0
        assert np.isfinite(r.positions).all() and np.isfinite(r.rotations).all()
        assert r.positions.shape[0] == int(SECONDS * 30)
    assert fight_a.summary["character_attacks"] > 0
    assert fight_a.summary["gesture_events"]["player_attacking"] > 0  # the recogniser ran


def test_same_seed_same_json_other_seed_differs(fight_models, fight_a):
    g, s = fight_models
    again = simulate_fight(FightConfig(condition="A", bot="aggressive", seconds=SECONDS, seed=0), g, s)
    assert _strip(again.summary) == _strip(fight_a.summary)
    assert np.array_equal(again.positions, fight_a.positions)
    other = simulate_fight(FightConfig(condition="A", bot="aggressive", seconds=SECONDS, seed=1), g, s)
    assert _strip(other.summary) != _strip(fight_a.summary)
    assert other.summary["bot_info"] != fight_a.summary["bot_info"]


def test_conditions_reach_the_behaviour(fight_a, fight_d):
    m = load_machine("sword_fighting")
    for r, name in ((fight_a, "A"), (fight_d, "D")):
        assert r.summary["behaviour_parameters"] == m.resolve_parameters(name, None)
    a, d = fight_a.summary, fight_d.summary
    # A: p_C = p_D = 0 exactly, so never a counter attack nor a quick defence
    assert a["character_attacks_by_reason"].get("counter", 0) == 0
    assert not any(r["cancel_reason"] == "quick_defence" for r in a["attacks"])
    # D: p_C = 1 counters the player's strikes the recogniser reports; p_D = 1 quick-defends
    assert d["character_attacks_by_reason"].get("counter", 0) > 0
    assert d["gesture_events"]["player_attacked"] > 0
    # proactive attacks per defending second: A's lambda 1 against D's 0.3 (same bot stream)
    rate = lambda s: s["character_attacks_by_reason"].get("proactive", 0) / s["state_seconds"]["Defending"]  # noqa: E731
    assert rate(a) > rate(d)


def test_control_condition_uses_no_recogniser_nor_model(monkeypatch):
    import gfnn.gesture.runtime as gr
    import gfnn.sword.runtime as sr

    def boom(*a, **k):
        raise AssertionError("condition C must not build a recogniser or an animator")

    monkeypatch.setattr(gr.GestureRecognizer, "__init__", boom)
    monkeypatch.setattr(sr.SwordAnimator, "__init__", boom)
    cfg = FightConfig(condition="C", bot="steady", seconds=6.0, seed=2, control_block_takes=1,
                      control_block_take_s=15.0)
    s = simulate_fight(cfg, None, None).summary
    assert s["gesture_events"] == {"player_attacking": 0, "player_attacked": 0, "outside_strikes": 0}
    assert s["player_strikes"] == 0 and s["models"]["gesture"] is None and s["models"]["sword"] is None
    assert s["state_seconds"] is None and s["models"]["block_clips"] > 0


def test_framework_conditions_need_models():
    with pytest.raises(ValueError, match="gesture model and a sword model"):
        simulate_fight(FightConfig(condition="A", seconds=2.0), None, None)


def _check_blend_in(r, n):
    """Each clip start: shown[a0 + i] = lerp(shown[a0 - 1], clip[first + i], (i + 1) / n)."""
    checked = 0
    for c in r.clips:
        a0 = c["start_frame"]
        if a0 < 1 or c["end_frame"] - a0 < n or a0 + n >= len(r.positions):
            continue
        src = r.positions[a0 - 1]
        take = r.clip_takes[c["name"]]
        for i in range(n):
            w = (i + 1) / n
            want = (1 - w) * src + w * take.positions[c["first"] + i]
            assert np.allclose(r.positions[a0 + i], want, atol=1e-6), (c["name"], i)
            # rotations: slerp, the shown rotation a fraction w of the way along the arc
            r0, r1 = r.rotations[a0 - 1], take.rotations[c["first"] + i]
            full = Q.q_angle(Q.qmul(Q.qinv(r0), r1))
            part = Q.q_angle(Q.qmul(Q.qinv(r0), r.rotations[a0 + i]))
            assert np.allclose(part, w * full, atol=1e-5), (c["name"], i)
        checked += 1
    return checked


def test_blends_are_linear_and_continuous(fight_c):
    n = 15  # 0.5 s at 30 fps
    r = fight_c
    P = r.positions
    assert _check_blend_in(r, n) > 0
    starts = {c["start_frame"] for c in r.clips}
    back = 0
    for c in r.clips:
        e = c["end_frame"]
        if e + n < len(P) and not any(e <= a <= e + n for a in starts):
            # the way back to the guard (condition C's idle pose): lerp from the clip's last frame
            for i in range(n):
                w = (i + 1) / n
                assert np.allclose(P[e + i], (1 - w) * P[e - 1] + w * r.guard[0], atol=1e-6)
            back += 1
    assert back > 0
    # without blends the same fight jumps at the clip boundaries
    cut = simulate_fight(FightConfig(condition="C", bot="aggressive", seconds=SECONDS, seed=0, blend_s=0.0,
                                     control_block_takes=1, control_block_take_s=20.0), None, None)
    starts = [c["start_frame"] for c in fight_c.clips if c["kind"] == "block" and c["start_frame"] > 0]
    j_blend = np.linalg.norm(np.diff(fight_c.positions, axis=0), axis=-1).max(-1)
    j_cut = np.linalg.norm(np.diff(cut.positions, axis=0), axis=-1).max(-1)
    assert max(j_cut[a - 1] for a in starts) > 2 * max(j_blend[a - 1] for a in starts)
    assert max(j_blend[a - 1] for a in starts) < 10.0   # cm per frame at a block clip's start


def test_framework_blend_into_attack_clips(fight_a):
    assert _check_blend_in(fight_a, 15) > 0


def test_tracking_dropouts_never_make_nan(fight_models):
    g, s = fight_models
    r = simulate_fight(FightConfig(condition="D", bot="steady", seconds=8.0, seed=4, dropout_rate=3.0), g, s)
    rb = r.summary["robustness"]
    assert rb["player_untracked_ticks"] > 0 and rb["recogniser_missing_samples"] > 0
    assert rb["animator_held_inputs"] > 0 and rb["nan_poses"] == 0
    assert np.isfinite(r.positions).all() and np.isfinite(r.rotations).all()
    _check_counts(r.summary)


def test_bots_are_scripted_streams_in_both_frames():
    with pytest.raises(ValueError, match="steady.*aggressive.*cautious.*feinter"):
        make_bot("nobody", 0, 5.0)
    a, b = make_bot("steady", 3, 6.0), make_bot("steady", 3, 6.0)
    assert np.array_equal(a.recording.positions, b.recording.positions, equal_nan=True)
    assert len(a.recording) == 540 and a.sword.hilt.shape == (540, 3)
    h30, t30, v30 = a.sword_30fps()
    assert h30.shape == (180, 3) and np.array_equal(h30, a.sword.hilt[::3], equal_nan=True)
    # character frame: the player stands at D in front (+z), its head about its height up
    assert np.nanmedian(a.sword.head[:, 2]) == pytest.approx(a.distance_cm, abs=25.0)
    assert np.nanmedian(a.sword.head[:, 1]) == pytest.approx(0.93 * a.height_cm, abs=10.0)
    assert all(s.windup_s <= s.cut_s <= s.end_s <= s.recovery_end_s for s in a.strikes)
    rate = {n: np.mean([len(make_bot(n, k, 40.0).strikes) for k in range(3)]) for n in BOTS}
    assert rate["aggressive"] > rate["steady"] > rate["cautious"]
    feints = lambda n: sum(d["kind"] == "feint" for k in range(3)  # noqa: E731
                           for d in make_bot(n, k, 40.0).recording.meta["distractors"])
    assert feints("feinter") > feints("steady")


def test_a_fight_runs_without_torch(fight_models):
    """The interaction runtime is numpy only (the recogniser and the animation model run on
    their numpy runtimes; STYLE.md's dependency directions)."""
    import subprocess
    import sys

    g, s = fight_models
    code = ("import sys; from gfnn.interaction.fight import FightConfig, run_fight;"
            f"run_fight(FightConfig(condition='A', seconds=1.0), {str(g)!r}, {str(s)!r});"
            "bad = [m for m in sys.modules if m == 'torch' or m.startswith('torch.')];"
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def test_a_loaded_machine_is_run_without_reading_its_file_again(fight_models, fight_a, tmp_path):
    """``simulate_fight(..., machine=m)`` runs the machine it is given (the CLI checks a
    designer's file once and passes it on): the file may be gone by then, and the fight is the
    one the same machine gives when it is loaded by name."""
    from importlib import resources

    g, s = fight_models
    mine = tmp_path / "mine.toml"
    mine.write_text(resources.files("gfnn.behaviour").joinpath("machines/sword_fighting.toml").read_text())
    m = load_machine(mine)
    mine.unlink()
    cfg = FightConfig(condition="A", bot="aggressive", seconds=SECONDS, seed=0, machine=str(mine))
    with pytest.raises(FileNotFoundError):
        simulate_fight(cfg, g, s)                       # loading by path: the file is gone
    r = simulate_fight(cfg, g, s, machine=m)
    assert r.summary["config"]["machine"] == str(mine)
    assert {k: r.summary[k] for k in SPEC_KEYS} == {k: fight_a.summary[k] for k in SPEC_KEYS}
    assert r.summary["character_attacks"] == fight_a.summary["character_attacks"]


def test_progress_is_reported_once_per_simulated_second():
    calls = []
    simulate_fight(FightConfig(condition="C", bot="steady", seconds=2.5, seed=0, control_block_takes=1,
                               control_block_take_s=5.0), progress=lambda done, total: calls.append((done, total)))
    assert calls == [(90, 225), (180, 225), (225, 225)]
