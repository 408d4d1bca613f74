"""``gfnn behaviour`` CLI: the --json contract of SPEC.md."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from gfnn.behaviour.cli import app

runner = CliRunner(env={"COLUMNS": "200"})  # errors unwrapped, whatever the terminal


@pytest.mark.parametrize("preset, lam", [("A", 1.0), ("D", 0.3)])
def test_simulate_json_contract(preset, lam):
    r = runner.invoke(app, ["simulate", "--preset", preset, "--seconds", "400", "--seed", "3", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    for key in ("attacks_per_defending_second", "counter_attacks"):
        assert key in d
    assert isinstance(d["counter_attacks"], int)
    assert d["lambda_A"] == lam and d["preset"] == preset
    assert abs(d["attacks_per_defending_second"] - lam) < 5 * (lam / d["defending_seconds"]) ** 0.5
    assert (d["counter_attacks"] == 0) == (preset == "A")
    again = json.loads(runner.invoke(app, ["simulate", "--preset", preset, "--seconds", "400", "--seed", "3", "--json"]).stdout)
    assert again == d


def test_simulate_text_and_errors(tmp_path):
    r = runner.invoke(app, ["simulate", "--preset", "A", "--seconds", "60"])
    assert r.exit_code == 0 and "proactive attacks per Defending second" in r.stdout
    r = runner.invoke(app, ["simulate", "--preset", "Z", "--seconds", "10"])
    assert r.exit_code == 2 and "unknown preset 'Z' (known: A, D)" in r.output, r.output
    tr = tmp_path / "trace.jsonl"
    r = runner.invoke(app, ["simulate", "--machine", "greeting", "--seconds", "30", "--trace", str(tr), "--json"])
    assert r.exit_code == 0, r.output
    rows = [json.loads(x) for x in tr.read_text().splitlines()]
    assert rows[0]["target"] == "Idle" and rows[0]["trigger"] == "start"


def test_show_formats(tmp_path):
    r = runner.invoke(app, ["show"])
    assert r.exit_code == 0 and r.stdout.startswith("stateDiagram-v2")
    r = runner.invoke(app, ["show", "sword_fighting", "--format", "dot", "--active", "Defending"])
    assert r.exit_code == 0 and 'Defending [label="Defending", fillcolor="#ff9966"' in r.stdout
    out = tmp_path / "g.mmd"
    r = runner.invoke(app, ["show", "greeting", "--simulate", "20", "-o", str(out)])
    assert r.exit_code == 0 and "class " in out.read_text()
    r = runner.invoke(app, ["show", "--active", "Nowhere"])
    assert r.exit_code == 2 and "unknown state 'Nowhere' (states: Walking," in r.output, r.output
    r = runner.invoke(app, ["show", "--format", "png"])
    assert r.exit_code == 2 and "--format must be mermaid or dot, got 'png'" in r.output, r.output


def test_validate(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[machine]\ninitial = "A"\n[states.A]\n[[states.A.transitions]]\nto = "B"\non = "x"\n')
    r = runner.invoke(app, ["validate", "sword_fighting", str(bad)])
    assert r.exit_code == 2
    assert "ok " in r.stdout and "unknown state 'B'" in r.output and "unknown event 'x'" in r.output


def test_mounted_under_gfnn():
    """Through the top-level ``gfnn`` app when every mounted part imports."""
    try:
        from gfnn.cli import app as top
    except ModuleNotFoundError as exc:  # another part of the project not built yet
        pytest.skip(f"gfnn.cli does not import yet: {exc}")
    r = runner.invoke(top, ["behaviour", "simulate", "--preset", "D", "--seconds", "100", "--seed", "0", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert "attacks_per_defending_second" in d and "counter_attacks" in d


def _edited(tmp_path, old: str, new: str, name: str = "m.toml"):
    from importlib import resources

    text = resources.files("gfnn.behaviour").joinpath("machines/sword_fighting.toml").read_text()
    assert text.count(old) == 1
    p = tmp_path / name
    p.write_text(text.replace(old, new))
    return p


def test_simulate_survives_a_designers_extra_counter_transition(tmp_path):
    """A second Defending -> CounterAttack transition (on player_attacking) once made the counter
    fraction exceed 1 and the run die in a square root ("math domain error")."""
    p = _edited(tmp_path, '''to = "CounterAttack"
on = "player_attacked"
probability = "p_C"
''', '''to = "CounterAttack"
on = "player_attacked"
probability = "p_C"

[[states.Defending.transitions]]
to = "CounterAttack"
on = "player_attacking"
guard = "p_C > 0.5"
''')
    r = runner.invoke(app, ["simulate", "--machine", str(p), "--preset", "D", "--seconds", "200", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert d["counter_attacks"] <= d["counter_opportunities"]          # only the player_attacked ones
    lo, hi = d["counter_fraction_ci95"]
    assert 0 <= lo <= d["counter_fraction"] <= hi <= 1
    parallel = {k: v for k, v in d["transitions"].items() if k.startswith("Defending->CounterAttack")}
    assert set(parallel) == {"Defending->CounterAttack#1", "Defending->CounterAttack#2"}   # apart, not summed
    assert parallel["Defending->CounterAttack#2"] > 0
    assert d["scenario_kind"] == "sword fight"
    assert "--preset D" in d["command"] and "--dt" not in d["command"]


def test_simulate_names_a_guard_that_fails_as_it_runs_and_the_scenario(tmp_path):
    p = _edited(tmp_path, 'on = "player_attacked"\nprobability = "p_C"\n',
                'on = "player_attacked"\nprobability = "p_C"\nguard = "event.progress / 0 > 1"\n')
    r = runner.invoke(app, ["simulate", "--machine", str(p), "--preset", "D", "--seconds", "60"])
    assert r.exit_code == 2 and "Traceback" not in r.output and "╭" not in r.output, r.output
    said = " ".join(r.output.split())          # the guard's place in the file, its text and the error
    assert "guard" in said and "event.progress / 0 > 1" in said and "division by zero" in said, said
    r = runner.invoke(app, ["simulate", "--machine", "greeting", "--seconds", "20", "--json"])
    d = json.loads(r.stdout)
    assert d["scenario_kind"].startswith("random events") and "--preset" not in d["command"]   # not "--preset None"
    r = runner.invoke(app, ["simulate", "--machine", "greeting", "--seconds", "20", "--event-rate", "-1"])
    assert r.exit_code == 2 and "--event-rate" in r.output, r.output
    for opt, value in (("--seconds", "1e12"), ("--dt", "1e-12")):     # asked for terabytes before
        r = runner.invoke(app, ["simulate", "--machine", "greeting", opt, value])
        assert r.exit_code == 2 and "more than 10,000,000" in r.output and "ticks" in r.output, r.output


def test_validate_reports_a_text_probability_and_every_problem_at_once(tmp_path):
    p = _edited(tmp_path, 'probability = "p_C"', '''probability = "'abc'"''')
    r = runner.invoke(app, ["validate", str(p)])
    assert r.exit_code == 2 and "must be a number or a numeric expression, got \"'abc'\"" in r.output, r.output
    # a typo'd target and an unreachable state: both, in one run
    q = _edited(tmp_path, '[states.CounterAttack]\n', '[states.Taunting]\n[[states.Taunting.transitions]]\n'
                'to = "Attacking"\nalways = true\n\n[states.CounterAttack]\n', "q.toml")
    q.write_text(q.read_text().replace('to = "ProactiveAttack"', 'to = "ProactivAttack"', 1))
    r = runner.invoke(app, ["validate", str(q)])
    said = " ".join(r.output.split())
    assert r.exit_code == 2 and "ProactivAttack" in said and "states.Taunting: unreachable" in said, said
