"""``gfnn fight`` through typer's CliRunner: the SPEC's JSON, outputs and error paths."""

from __future__ import annotations

import csv
import json

import pytest
from typer.testing import CliRunner

from gfnn.cli import app

runner = CliRunner()
SPEC_KEYS = ("player_strikes", "blocked_fraction", "character_attacks", "hits_taken", "hits_landed")


def _run(*args):
    return runner.invoke(app, ["fight", *map(str, args)])


def test_fight_json_bvh_and_trace(fight_models, tmp_path):
    g, s = fight_models
    bvh, trace = tmp_path / "fight.bvh", tmp_path / "trace.csv"
    r = _run("--condition", "D", "--bot", "feinter", "--seconds", 5, "--seed", 3, "--json",
             "--gesture-model", g, "--sword-model", s, "--bvh", bvh, "--trace", trace, "--take", tmp_path / "f.npz")
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    from gfnn.sword.take import load_npz

    tk = load_npz(tmp_path / "f.npz")             # the character and the player's sword, for gfnn view
    assert tk.num_frames == 150 and tk.player_valid.any() and len(tk.skeleton) == 25
    for k in SPEC_KEYS:
        assert k in out
    assert out["condition"] == "D" and out["bot"] == "feinter" and out["seed"] == 3
    assert out["command"].startswith("gfnn fight --condition D")
    from gfnn.motion import load_bvh

    m = load_bvh(bvh)
    assert m.fps == pytest.approx(30.0) and len(m.global_positions()) == 150
    rows = list(csv.DictReader(open(trace)))
    assert len(rows) == 450 and rows[0]["state"] == "Defending" and "is_close" in rows[0]["events"]
    n_attacking = sum(r_["events"].count("player_attacking") for r_ in rows)
    assert n_attacking == out["gesture_events"]["player_attacking"]
    # writing a trace does not change the fight
    from gfnn.interaction.fight import FightConfig, run_fight

    plain = run_fight(FightConfig(condition="D", bot="feinter", seconds=5, seed=3), g, s)
    for k in ("strikes", "attacks", "gesture_events", "hit_by_player_events", *SPEC_KEYS):
        assert json.loads(json.dumps(plain[k])) == out[k], k


def test_fight_control_condition_needs_no_model_and_prints_a_summary(tmp_path):
    r = _run("--condition", "c", "--bot", "steady", "--seconds", 4, "--seed", 1, "--trace", tmp_path / "t.json")
    assert r.exit_code == 0, r.output
    assert "condition C" in r.stdout and "blocked fraction" in r.stdout
    rows = json.loads((tmp_path / "t.json").read_text())
    assert len(rows) == 360 and all(r_["label"] == "none" for r_ in rows)


@pytest.mark.parametrize("args, needle", [
    (["--condition", "B"], "--condition must be one of C, A, D"),
    (["--condition", "C", "--bot", "robot"], "steady, aggressive, cautious, feinter"),
    (["--condition", "C", "--seconds", "0"], "--seconds"),
])
def test_fight_bad_arguments_exit_2(args, needle):
    r = _run(*args)
    assert r.exit_code == 2 and needle in r.output


def test_fight_model_errors_exit_2(fight_models, tmp_path, monkeypatch):
    import gfnn.interaction.cli as icli

    g, s = fight_models
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    r = _run("--condition", "A", "--seconds", 2, "--gesture-model", bad, "--sword-model", s)
    assert r.exit_code == 2 and "--gesture-model" in r.output and "gfnn gesture train" in r.output
    r = _run("--condition", "A", "--seconds", 2, "--gesture-model", g, "--sword-model", g)
    assert r.exit_code == 2 and "--sword-model" in r.output and "gfnn sword train" in r.output
    monkeypatch.setattr(icli, "DEFAULT_GESTURE", tmp_path / "missing" / "gesture.json")
    r = _run("--condition", "D", "--seconds", 2)
    assert r.exit_code == 2 and "--gesture-model" in r.output and "gfnn gesture train" in r.output


def test_fight_runs_a_designers_machine_and_names_a_missing_preset(fight_models, tmp_path):
    """`gfnn fight --machine` (and `gfnn serve --machine`): an edited machine in a fight, which
    was reachable only from Python."""
    from importlib import resources

    g, s = fight_models
    text = resources.files("gfnn.behaviour").joinpath("machines/sword_fighting.toml").read_text()
    assert text.count("[states.Defending]") == 1
    mine = tmp_path / "mine.toml"
    mine.write_text(text.replace("Defending", "Guarding"))       # renamed everywhere: still a sword machine
    r = _run("--condition", "D", "--seconds", 3, "--seed", 1, "--json", "--gesture-model", g, "--sword-model", s,
             "--machine", mine)
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert out["config"]["machine"] == str(mine) and f"--machine {mine}" in out["command"]
    assert out["state_seconds"]["Guarding"] > 0 and "Defending" not in out["state_seconds"]   # ran the edited one
    assert f"--gesture-model {g}" in out["command"] and f"--sword-model {s}" in out["command"]   # re-runnable
    nop = tmp_path / "nopreset.toml"
    nop.write_text(text.replace("[presets.D]", "[presets.Defensive]"))
    r = _run("--condition", "D", "--seconds", 3, "--gesture-model", g, "--sword-model", s, "--machine", nop)
    assert r.exit_code == 2 and "no preset D" in r.output and "presets here: A, Defensive" in r.output, r.output
    r = _run("--condition", "A", "--seconds", 3, "--machine", tmp_path / "absent.toml")
    assert r.exit_code == 2 and "--machine" in r.output


def test_fight_checks_models_and_outputs_before_it_runs(fight_models, tmp_path):
    from gfnn.io import save_model
    from gfnn.io.examples import example_predictor

    g, s = fight_models
    save_model(tmp_path / "other", example_predictor("linear"))       # a gfnn model, not a defence model
    r = _run("--condition", "A", "--seconds", 2, "--gesture-model", g, "--sword-model", tmp_path / "other.json")
    assert r.exit_code == 2 and "--sword-model" in r.output and "not a defence model" in r.output, r.output
    r = _run("--condition", "A", "--seconds", 2, "--gesture-model", g, "--sword-model", s.parent)   # the run folder
    assert r.exit_code == 0, r.output
    r = _run("--condition", "C", "--seconds", 2, "--bvh", "/proc/x.bvh")
    assert r.exit_code == 2 and "--bvh /proc/x.bvh: cannot" in r.output
    r = _run("--condition", "C", "--seconds", 2, "--take", tmp_path / "t.bvh")
    assert r.exit_code == 2 and "--take" in r.output and ".npz" in r.output
    r = _run("--condition", "C", "--seconds", 2, "--trace", tmp_path / "t.txt")
    assert r.exit_code == 2 and ".json or .csv" in r.output
    r = _run("--condition", "C", "--seconds", "1e9")
    assert r.exit_code == 2 and "--seconds must be in (0, 86400]" in r.output
    r = _run("--condition", "C", "--seconds", 2, "--seed", "-1")
    assert r.exit_code == 2 and "--seed" in r.output
