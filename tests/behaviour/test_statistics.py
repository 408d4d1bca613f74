"""Statistical checks of lambda_A (eq. 5.9), p_C and p_D (§5.5.2) on simulated fights.

Tolerances come from the sample size: given the time T spent Defending, proactive
(Random timer) attacks are a Poisson count with mean lambda_A * T (the exponential is
memoryless, so interrupted waits do not bias it); Bernoulli decisions per event
occurrence give a Binomial count. We accept within Z = 4.5 standard deviations, so a
correct engine fails a test about once in 150 000 runs, and the seeds are fixed anyway.
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from gfnn.behaviour.simulate import SwordScenario, simulate_sword_fight

Z = 4.5


def _poisson_ok(count: int, mean: float) -> bool:
    return abs(count - mean) <= Z * math.sqrt(mean)


def _binomial_ok(k: int, n: int, p: float) -> bool:
    return abs(k - n * p) <= Z * math.sqrt(n * p * (1 - p)) + 1e-9


@pytest.mark.parametrize(
    "preset, lam, dt",
    [("A", 1.0, 1 / 90), ("D", 0.3, 1 / 90), ("A", 1.0, 0.25), ("D", 0.3, 0.25)],
)
def test_proactive_attack_rate_per_defending_second(preset, lam, dt):
    sc = replace(SwordScenario(), dt=dt)
    s, b = simulate_sword_fight(preset, 3000.0, seed=7, scenario=sc, keep_trace=True)
    T = s["defending_seconds"]
    n = s["proactive_attacks"]
    assert s["lambda_A"] == lam
    assert n > 300
    assert _poisson_ok(n, lam * T), (n, lam * T)
    assert s["attacks_per_defending_second"] == pytest.approx(n / T)
    lo, hi = s["attacks_per_defending_second_ci95"]
    assert lo < s["attacks_per_defending_second"] < hi
    # only Random-timer attacks are in the count; counters are separate
    timer_entries = [e for e in b.trace if e.taken and e.trigger == "timer" and e.source == "Defending"]
    counter_entries = [e for e in b.trace if e.taken and e.target == "CounterAttack"]
    assert len(timer_entries) == n
    assert len(counter_entries) == s["counter_attacks"]
    assert s["character_attacks"] == n + s["counter_attacks"]
    if preset == "A":
        assert s["counter_attacks"] == 0 and s["quick_defences"] == 0
    else:
        assert s["counter_attacks"] > 300


def test_wrong_rate_would_be_detected():
    """The tolerance is tight enough to reject a 15 % rate error at this sample size."""
    s, _ = simulate_sword_fight("A", 3000.0, seed=7)
    T, n = s["defending_seconds"], s["proactive_attacks"]
    assert not _poisson_ok(n, 1.15 * T) and not _poisson_ok(n, 0.85 * T)


@pytest.mark.parametrize("p_c, p_d", [(0.3, 0.6), (0.8, 0.1)])
def test_counter_and_quick_defence_frequencies(p_c, p_d):
    s, _ = simulate_sword_fight(None, 3000.0, seed=3, params={"lambda_A": 0.6, "p_C": p_c, "p_D": p_d})
    k, n = s["counter_attacks"], s["counter_opportunities"]
    assert n > 400 and _binomial_ok(k, n, p_c), (k, n, p_c)
    k, n = s["quick_defences"], s["quick_defence_opportunities"]
    assert n > 200 and _binomial_ok(k, n, p_d), (k, n, p_d)


def test_preset_d_always_counters_and_quick_defends():
    s, _ = simulate_sword_fight("D", 600.0, seed=1)
    assert s["counter_attacks"] == s["counter_opportunities"] > 50
    assert s["quick_defences"] == s["quick_defence_opportunities"] > 20
    assert s["declined"] == {}
