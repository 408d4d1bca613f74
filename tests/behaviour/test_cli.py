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
    assert r.exit_code == 2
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
    assert runner.invoke(app, ["show", "--active", "Nowhere"]).exit_code == 2
    assert runner.invoke(app, ["show", "--format", "png"]).exit_code == 2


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
