"""The tick-driven engine on fig. 5-5 and on small machines (§5.5, eq. 5.9)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from gfnn.behaviour import (
    STRIKES,
    Behaviour,
    BehaviourError,
    Event,
    Expression,
    TraceEntry,
    load_machine,
)
from gfnn.behaviour.simulate import simulate_random, simulate_sword_fight


def _taken(outs):
    return [o for o in outs if isinstance(o, TraceEntry) and o.taken]


def _exprs(outs):
    return [o for o in outs if isinstance(o, Expression)]


def _until_state(b: Behaviour, target: str, dt: float = 0.05, limit: float = 200.0):
    outs = []
    while b.state != target:
        outs += b.tick(dt)
        assert b.time < limit, f"never reached {target}"
    return outs


def test_every_transition_of_fig_5_5(sword):
    b = Behaviour(sword, preset="D", seed=3)
    outs = b.start()
    assert b.state == "Walking" and _exprs(outs)[0].data == {"type": "walk", "target": "player"}
    b.tick(0.5, ["is_close"])
    assert b.state == "Defending"

    # Player attacked with p_C = 1 -> Counter attack -> Attacking, symmetric strike
    outs = b.tick(0.01, [Event("player_attacked", {"direction": "Left", "progress": 0.5})])
    assert [e.target for e in _taken(outs)] == ["CounterAttack", "Attacking"]
    (atk,) = _exprs(outs)
    assert atk.data["type"] == "attack" and atk.data["reason"] == "counter"
    assert atk.data["direction"] == "right" and atk.data["player_direction"] == "left"

    outs = b.tick(0.01, ["attack_finished"])
    assert b.state == "Defending" and _exprs(outs)[0].type == "defend"

    # Random timer -> Proactive attack -> Attacking with a random direction
    outs = _until_state(b, "Attacking")
    tr = _taken(outs)
    assert [e.target for e in tr] == ["ProactiveAttack", "Attacking"] and tr[0].trigger == "timer"
    (atk,) = [e for e in _exprs(outs) if e.type == "attack"]
    assert atk.data["reason"] == "proactive" and atk.data["direction"] in STRIKES

    # Player attacking with p_D = 1 -> Quick defence -> Defending
    outs = b.tick(0.01, [Event("player_attacking", {"direction": "up", "progress": 0.1})])
    assert [e.target for e in _taken(outs)] == ["QuickDefence", "Defending"]
    assert _exprs(outs)[0].data == {"type": "cancel_attack", "reason": "quick_defence", "threat": "up"}

    # Hit by player -> Attack interrupted -> Defending
    _until_state(b, "Attacking")
    outs = b.tick(0.01, ["hit_by_player"])
    assert [e.target for e in _taken(outs)] == ["AttackInterrupted", "Defending"]

    taken = {e.transition for e in b.trace if e.taken and e.transition}
    assert taken == {t.key for t in sword.transitions()}


def test_events_ignored_where_no_transition_listens(sword):
    b = Behaviour(sword, preset="D", seed=0)
    b.tick(0.1, ["attack_finished", "hit_by_player", Event("player_attacked", {"direction": "up"})])
    assert b.state == "Walking"
    assert b.event_counts[("Walking", "player_attacked")] == 1


def test_unknown_event_and_bad_dt(sword):
    b = Behaviour(sword, seed=0)
    with pytest.raises(ValueError, match="unknown event 'is_clsoe'"):
        b.tick(0.1, ["is_clsoe"])
    with pytest.raises(ValueError, match="dt"):
        b.tick(-1.0)
    lax = Behaviour(sword, seed=0, strict_events=False)
    lax.tick(0.1, ["is_clsoe"])
    assert lax.state == "Walking"


def _attacking_exits_lead_to_defending(trace):
    taken = [e for e in trace if e.taken]
    n = 0
    for i, e in enumerate(taken):
        if e.source != "Attacking":
            continue
        n += 1
        j, cur = i, e
        while cur.target != "Defending":  # follow the immediate chain at the same instant
            j += 1
            nxt = taken[j]
            assert nxt.source == cur.target and nxt.trigger == "always" and nxt.time == cur.time
            cur = nxt
    return n


@pytest.mark.parametrize("preset", ["A", "D"])
def test_attacking_always_returns_to_defending(preset):
    _, b = simulate_sword_fight(preset, 300.0, seed=5, keep_trace=True)
    assert _attacking_exits_lead_to_defending(b.trace) > 50
    # transient states take no time
    occ = b.occupancy()
    for s in ("ProactiveAttack", "CounterAttack", "QuickDefence", "AttackInterrupted"):
        assert occ[s] == 0.0


def test_attacking_returns_to_defending_under_arbitrary_event_storms(sword):
    _, b = simulate_random(sword, 200.0, seed=11, preset="D", event_rate=3.0, keep_trace=True)
    assert _attacking_exits_lead_to_defending(b.trace) > 100
    assert b.state in ("Defending", "Attacking")


def test_seeded_replays_are_identical():
    s1, b1 = simulate_sword_fight("D", 120.0, seed=42, keep_trace=True)
    s2, b2 = simulate_sword_fight("D", 120.0, seed=42, keep_trace=True)
    _, b3 = simulate_sword_fight("D", 120.0, seed=43, keep_trace=True)
    assert b1.trace == b2.trace and len(b1.trace) > 50
    assert s1 == s2
    assert b1.trace != b3.trace


def test_same_script_same_outputs(sword):
    script = [(0.3, ["is_close"])] + [(0.05, ["attack_finished"] if k % 10 == 0 else []) for k in range(200)]
    script += [(0.01, [Event("player_attacked", {"direction": "down_left"})])]
    script += [(0.07, ["attack_finished"] if k % 7 == 0 else []) for k in range(300)]
    runs = []
    for _ in range(2):
        b = Behaviour(sword, preset="A", seed=9)
        outs = []
        for dt, evs in script:
            outs += b.tick(dt, evs)
        runs.append(outs)
    assert runs[0] == runs[1] and len(_exprs(runs[0])) > 10


TIMER_MACHINE = """
[machine]
name = "timer"
initial = "A"
[parameters]
rate = 2.0
[states.A]
[[states.A.transitions]]
to = "B"
timer = {{ {timer} }}
[states.B]
[[states.B.transitions]]
to = "A"
always = true
"""


def _fire_intervals(path, dt: float, seconds: float):
    b = Behaviour(load_machine(path), seed=1)
    n = int(round(seconds / dt))
    for k in range(n):
        b.tick((k + 1) * dt - b.time)
    fires = np.array([e.time for e in b.trace if e.target == "B"])
    return np.diff(np.concatenate([[0.0], fires])), n


@pytest.mark.parametrize("dt", [1 / 90, 0.5, 2.0])
def test_exponential_timer_exact_for_any_dt(write_machine, dt):
    """Eq. 5.9 sampled on entry and stamped at the sampled time: intervals ~ Exp(rate)
    whatever the tick length, even when several fire within one tick."""
    p = write_machine(TIMER_MACHINE.format(timer='exponential = "rate"'))
    iv, n_ticks = _fire_intervals(p, dt, 1500.0)
    assert len(iv) > 2500
    ks = stats.kstest(iv, "expon", args=(0, 0.5))
    assert ks.pvalue > 1e-3, ks
    # quantised firing (at tick ends) would make every interval a multiple of dt
    if dt >= 0.5:
        assert np.mean(np.abs(iv / dt - np.round(iv / dt)) > 1e-6) > 0.9
        assert len(iv) > n_ticks  # more fires than ticks: several per tick


def test_uniform_and_fixed_timers(write_machine):
    iv, _ = _fire_intervals(write_machine(TIMER_MACHINE.format(timer="uniform = [1.0, 2.0]")), 0.3, 600.0)
    assert iv.min() >= 1.0 and iv.max() <= 2.0
    assert abs(iv.mean() - 1.5) < 5 * (1 / math.sqrt(12)) / math.sqrt(len(iv))
    iv, _ = _fire_intervals(write_machine(TIMER_MACHINE.format(timer="after = 0.75"), "f.toml"), 0.1, 30.0)
    np.testing.assert_allclose(iv, 0.75, atol=1e-9)


def test_rate_zero_never_fires(write_machine):
    p = write_machine(TIMER_MACHINE.format(timer="exponential = 0"))
    b = Behaviour(load_machine(p), seed=0)
    b.tick(1e6)
    assert b.state == "A" and b.pending_timers()[0][0] == math.inf


def test_declined_draws_are_traced(sword):
    b = Behaviour(sword, seed=2, params={"lambda_A": 0.0, "p_C": 0.5})
    b.tick(0.1, ["is_close"])
    n = 0
    while n < 400:
        b.tick(0.1, [Event("player_attacked", {"direction": "up"})])
        n += 1
        if b.state == "Attacking":
            b.tick(0.1, ["attack_finished"])
    declined = [e for e in b.trace if not e.taken]
    taken = [e for e in b.trace if e.taken and e.target == "CounterAttack"]
    assert len(declined) + len(taken) == b.event_counts[("Defending", "player_attacked")]
    assert all(e.transition == "Defending->CounterAttack#1" for e in declined)
    assert 120 < len(taken) < 280


def test_runtime_error_names_the_field(write_machine):
    p = write_machine(
        """
        [machine]
        initial = "A"
        [events.go]
        fields = { direction = "direction" }
        [states.A]
        [[states.A.transitions]]
        to = "B"
        timer = { after = 1.0 }
        [states.B]
        terminal = true
        on_enter = [{ type = "attack", direction = "=counter(event.direction)" }]
        """
    )
    b = Behaviour(load_machine(p), seed=0)
    with pytest.raises(BehaviourError, match=r"states\.B\.on_enter\[0\]\.direction"):
        b.tick(2.0)


def test_queries(sword):
    b = Behaviour(sword, preset="A", seed=0)
    assert b.state is None and b.available_events() == []
    b.tick(0.5)
    assert b.state == "Walking" and b.available_events() == ["is_close"]
    b.tick(0.25, ["is_close"])
    assert b.time_in_state == 0.0
    (t_fire, key), = b.pending_timers()
    assert key == "Defending->ProactiveAttack#0" and t_fire > b.time
    b.tick(0.01)
    assert math.isclose(b.occupancy()["Walking"], 0.75)


def test_payload_checked_on_delivery(sword, greeting):
    b = Behaviour(sword, seed=0)
    b.tick(0.1, ["is_close"])
    with pytest.raises(ValueError, match="field 'direction'"):
        b.tick(0.1, [Event("player_attacked", {"direction": "sideways"})])
    g = Behaviour(greeting, seed=0)
    with pytest.raises(ValueError, match="'helo' is not one of"):
        g.tick(0.1, [Event("gesture", {"label": "helo", "progress": 0.6})])
    # spellings and event forms accepted
    b2 = Behaviour(sword, preset="D", seed=0)
    b2.tick(0.1, [("is_close", {})])
    b2.tick(0.1, [{"name": "player_attacked", "direction": "Up-right", "progress": 0.5}])
    assert b2.state == "Attacking"
    exp = [e for e in b2.trace if e.target == "CounterAttack"][0]
    assert exp.to_dict()["event"] == "player_attacked"


_EVENT_NAMES = ["is_close", "player_attacking", "player_attacked", "attack_finished", "hit_by_player"]


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(0.0, 3.0, allow_nan=False),
            st.lists(st.tuples(st.sampled_from(_EVENT_NAMES), st.sampled_from(STRIKES)), max_size=3),
        ),
        max_size=60,
    ),
    st.integers(0, 2**32 - 1),
    st.floats(0.0, 1.0),
    st.floats(0.0, 1.0),
)
def test_invariants_under_arbitrary_scripts(sword, script, seed, p_c, p_d):
    """Time accounting is exact, traces are ordered in time, Attacking always goes back to
    Defending, and transient states take no time, whatever the event script."""
    b = Behaviour(sword, seed=seed, params={"lambda_A": 1.5, "p_C": p_c, "p_D": p_d})
    for dt, evs in script:
        b.tick(dt, [Event(n, {"direction": d, "progress": 0.5}) for n, d in evs])
    b.tick(0.0)
    occ = b.occupancy()
    assert math.isclose(sum(occ.values()), b.time, rel_tol=1e-9, abs_tol=1e-9)
    times = [e.time for e in b.trace]
    assert times == sorted(times)
    _attacking_exits_lead_to_defending(b.trace)
    assert b.state in ("Walking", "Defending", "Attacking")


def test_action_order_variables_and_chain_context(write_machine):
    """on_exit(source), transition actions, on_enter(target); `event` is the event that
    started a chain of immediate transitions; variables persist."""
    p = write_machine(
        """
        [machine]
        initial = "A"
        [variables]
        n = 0
        [maps.opposite]
        up = "down"
        down = "up"
        [events.go]
        fields = { direction = "direction" }
        [states.A]
        on_exit = [{ type = "exit_A" }]
        [[states.A.transitions]]
        to = "B"
        on = "go"
        actions = [{ set = { n = "=var.n + 1" } }, { type = "via", n = "=var.n" }]
        [states.B]
        on_enter = [{ type = "enter_B", d = "=opposite(event.direction)" }]
        [[states.B.transitions]]
        to = "A"
        always = true
        actions = [{ type = "chain", d = "=mirror(event.direction)", name = "=event.name" }]
        """
    )
    b = Behaviour(load_machine(p), seed=0)
    b.tick(0.1)
    outs = b.tick(0.1, [Event("go", {"direction": "up"})]) + b.tick(0.1, [Event("go", {"direction": "Down"})])
    got = [e.data for e in _exprs(outs)]
    assert got == [
        {"type": "exit_A"}, {"type": "via", "n": 1}, {"type": "enter_B", "d": "down"},
        {"type": "chain", "d": "up", "name": "go"},
        {"type": "exit_A"}, {"type": "via", "n": 2}, {"type": "enter_B", "d": "up"},
        {"type": "chain", "d": "down", "name": "go"},
    ]
    assert b.state == "A" and b.variables == {"n": 2}


def test_failing_event_is_all_or_nothing():
    """An action that fails on entry must not leave the machine stuck in a transient state."""
    from gfnn.behaviour import Behaviour, BehaviourError, Event, load_machine

    b = Behaviour(load_machine("sword_fighting"), preset="D", seed=0)
    b.tick(0.1, ["is_close"])
    assert b.state == "Defending"

    def snapshot():   # everything a later tick or the statistics read
        return (b.state, b.time, b.time_in_state, list(b.trace), b.pending_timers(), dict(b.variables),
                b.occupancy(), dict(b.event_counts), dict(b.transition_counts), dict(b.declined_counts),
                b.rng.bit_generator.state)

    b.tick(0.5)                         # some time in Defending: a proactive-attack timer is pending
    before = snapshot()
    assert before[4], "the test needs a pending timer to check it is kept"
    with pytest.raises(BehaviourError, match="cannot counter 'No gesture'"):   # delivered now (dt 0): the
        b.dispatch(Event("player_attacked", {"direction": "No gesture"}))        # tick's time step is not undone
    assert snapshot() == before         # state, timers, counts, RNG: as before the failed event
    with pytest.raises(BehaviourError, match="cannot counter 'No gesture'"):
        b.tick(0.1, [Event("player_attacked", {"direction": "No gesture"})])
    assert b.state == "Defending" and list(b.trace) == before[3]
    b.tick(0.1, [Event("player_attacked", {"direction": "Left"})])  # a valid strike still works
    assert b.state in ("Attacking", "Defending")
    assert any(t.target == "CounterAttack" for t in b.trace)


def test_simulations_count_the_expressions_they_emit():
    """The statistics list the emitted expressions by type and direction: in the sword
    scenario the attacks are the character's attacks, and every attack enters Attacking."""
    s, b = simulate_sword_fight("D", 60.0, seed=3)
    attacks = {k: v for k, v in s["expressions"].items() if k.startswith("attack:")}
    assert sum(attacks.values()) == s["character_attacks"] > 0
    assert all(k.split(":")[1] for k in attacks)
    entered = s["transitions"]["ProactiveAttack->Attacking"] + s["transitions"]["CounterAttack->Attacking"]
    assert entered == s["character_attacks"]
    left = s["transitions"]["Attacking->AttackInterrupted"] + s["transitions"]["Attacking->QuickDefence"]
    assert s["expressions"].get("cancel_attack", 0) == left > 0      # an attack left early is cancelled
    r, _ = simulate_random("greeting", 60.0, seed=1, event_rate=2.0)
    assert r["expressions"] and all(isinstance(v, int) and v > 0 for v in r["expressions"].values())
