"""The one-off ledger rebuild (benchmarks/locomotion_ledger_from_history.py): per-run records of
the non-headline settings recovered from consecutive commits' per-entry summaries."""

from __future__ import annotations

import copy
import importlib.util
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "locomotion_ledger_from_history.py"


@pytest.fixture(scope="module")
def rebuild():
    spec = importlib.util.spec_from_file_location("ledger_rebuild", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _run(seed, speed, lost=0.0):
    return {"seed": seed, "steps": 100, "val_loss": 0.1, "speed": {"mean": speed}, "path": {"mean": 10.0 + seed},
            "path_lost_fraction": lost}


def _summary(seeds, path, speed, completed, free, free_div):
    return {"seeds": seeds, "path_mean": sum(path) / len(path), "speed_mean": sum(speed) / len(speed),
            "completed_laps": completed, "free_rollouts": free, "free_rollouts_diverged": free_div}


def _commit(gfnn_runs, mann_runs, idle, clamped=None, lost_runs=None):
    d = {"models": {"gfnn_cubic_3x3": {"runs": gfnn_runs}, "mann8": {"runs": mann_runs}},
         "generator_config_hashes": ["g"], "data_fingerprints": {"fp": ["gfnn_cubic_3x3/seed0"]},
         "schedule": {"curves": {"gfnn_cubic_3x3": [[1, 0.5]]}}}
    if lost_runs is not None:
        d["claims_clamped"] = {"speed_mean_ratio_gfnn_over_mann8": {"lost_runs": lost_runs}}
    by_setting = {"idle": idle, **({"clamped": clamped} if clamped else {})}
    return {"date": "2026-12-01", "datasets": {"dog": d},
            "settings": {"dog": {"gfnn_cubic_3x3": {**by_setting, "start_test_seed0": {"ok": True}}}}}


def test_a_seed_added_between_commits_is_the_difference_of_the_summaries(rebuild):
    a = _commit([_run(0, 50.0)], [_run(0, 40.0)], _summary([0], [12.0], [30.0], 1, [3], [2]),
                _summary([0], [20.0], [25.0], 1, [3], [3]), lost_runs=0)
    b = _commit([_run(0, 50.0), _run(1, 20.0)], [_run(0, 40.0)],
                _summary([0, 1], [12.0, 18.0], [30.0, 10.0], 1, [3, 2], [2, 0]),
                _summary([0, 1], [20.0, 4000.0], [25.0, 5.0], 1, [3, 3], [3, 1]), lost_runs=1)
    runs = rebuild.headline_runs(b, "B")
    assert sorted(runs) == ["dog/gfnn_cubic_3x3/seed0", "dog/gfnn_cubic_3x3/seed1", "dog/mann8/seed0"]
    assert runs["dog/gfnn_cubic_3x3/seed0"]["val_curve"] == [[1, 0.5]] and runs["dog/gfnn_cubic_3x3/seed1"]["val_curve"] == []
    assert runs["dog/gfnn_cubic_3x3/seed0"]["data_fingerprint"] == "fp"
    rebuild.other_settings([("A", a), ("B", b)], runs)
    s0, s1 = (runs[f"dog/gfnn_cubic_3x3/seed{k}"]["settings"] for k in (0, 1))
    assert s0["idle"]["path"]["mean"] == pytest.approx(12.0) and s1["idle"]["path"]["mean"] == pytest.approx(18.0)
    assert s1["idle"]["speed"]["mean"] == pytest.approx(10.0)
    assert s0["idle"]["completed"] is True and s1["idle"]["completed"] is False     # one lap completed in all
    assert s0["idle"]["free_rollouts_diverged"] == [True, True, False]
    assert s1["idle"]["free_rollouts_diverged"] == [False, False]
    assert s1["clamped"]["path"]["mean"] == pytest.approx(4000.0)
    assert s0["clamped"]["path_lost"] is False and s1["clamped"]["path_lost"] is True  # lost_runs 0 -> 1
    assert "reconstructed" in s1["idle"] and s1["idle"]["steps"] == 100
    assert "idle" not in runs["dog/mann8/seed0"]["settings"]


def test_refuses_what_it_cannot_difference(rebuild):
    a = _commit([_run(0, 50.0)], [], _summary([0], [12.0], [30.0], 1, [3], [0]))
    two = _commit([_run(0, 50.0), _run(1, 20.0), _run(2, 21.0)], [],
                  _summary([0, 1, 2], [12.0, 1.0, 2.0], [30.0, 1.0, 2.0], 1, [3, 3, 3], [0, 0, 0]))
    with pytest.raises(SystemExit, match="added at once"):
        rebuild.other_settings([("A", a), ("B", two)], rebuild.headline_runs(two, "B"))
    b = _commit([_run(0, 50.0), _run(1, 20.0)], [], _summary([0, 1], [12.0, 1.0], [30.0, 1.0], 1, [3, 3], [0, 0]))
    changed = copy.deepcopy(b)
    changed["datasets"]["dog"]["models"]["gfnn_cubic_3x3"]["runs"][0]["speed"]["mean"] = 49.0  # seed 0 re-evaluated
    with pytest.raises(SystemExit, match="re-evaluated later"):
        rebuild.other_settings([("A", a), ("B", changed)], rebuild.headline_runs(b, "B"))
    with pytest.raises(SystemExit, match="no headline record"):
        rebuild.other_settings([("A", a)], {})
