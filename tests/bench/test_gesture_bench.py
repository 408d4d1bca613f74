"""benchmarks/gesture.py: aggregation over seeds, the Table 5-1 statements and the page."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from gfnn.gesture.evaluate import evaluate
from gfnn.gesture.model import GestureNetConfig
from gfnn.gesture.procedural import generate_dataset
from gfnn.gesture.runtime import load_gesture_model
from gfnn.gesture.train import GestureTrainConfig, train_gesture


@pytest.fixture(scope="module")
def gb(bench_script):
    return bench_script("gesture")


@pytest.fixture(scope="module")
def one_eval(tmp_path_factory):
    d = tmp_path_factory.mktemp("gesture_bench")
    takes = generate_dataset(3, 2, 8.0)
    _, _, path = train_gesture(takes, None, GestureNetConfig(hidden=(6, 6)),
                               GestureTrainConfig(epochs=1, sequence_frames=400, progress=False), out_dir=d)
    ev = evaluate(load_gesture_model(path), generate_dataset(4, 2, 8.0), generate_dataset(5, 1, 6.0, idle_only=True),
                  bootstrap=20)
    ev.update(epochs=1, seed=0, model_meta={"steps": 2, "train_frames": 1440})
    return ev


def test_aggregate_means_and_intervals_over_seeds(gb, one_eval):
    a, b = copy.deepcopy(one_eval), copy.deepcopy(one_eval)
    b["seed"] = 1
    for k in b["classes"]:
        b["classes"][k]["recall"] = 0.5
        a["classes"][k]["recall"] = 0.7
    agg = gb.aggregate([a, b])
    r = agg["classes"]["Up"]["recall_across_seeds"]
    assert r["n"] == 2 and r["mean"] == pytest.approx(0.6) and r["sd"] == pytest.approx(np.sqrt(0.02))
    assert r["ci95"][0] < 0.6 < r["ci95"][1]
    assert r["ci95"] == [0.0, 1.0] and r["ci95_clipped"] == [True, True]   # two seeds: t reaches past both ends
    assert agg["classes"]["No gesture"]["thesis"]["precision"] == 0.928
    single = gb.aggregate([one_eval])
    assert single["classes"]["Up"]["recall_across_seeds"]["ci95"] is None  # no interval from one seed


def test_rebuild_from_json_aggregates_the_stored_seeds_again(gb, one_eval, tmp_path, monkeypatch):
    import json

    a, b = copy.deepcopy(one_eval), copy.deepcopy(one_eval)
    b["seed"] = 1
    a["false_triggers_per_idle_min"], b["false_triggers_per_idle_min"] = 0.0, 0.5
    stale = {"meta": gb.metadata([0, 1]), "per_seed": [a, b], "claims": None}
    out = {"json": tmp_path / "g.json", "page": None, "discussion": None}
    out["json"].write_text(json.dumps(stale))
    monkeypatch.setattr(gb, "ROOT", tmp_path)   # relative names in the printout
    assert gb.rebuild_from_json(out) == 0
    res = json.loads(out["json"].read_text())
    ft = res["false_triggers_per_idle_min_across_seeds"]
    assert ft["mean"] == pytest.approx(0.25) and ft["ci95"][0] == 0.0 and ft["ci95_clipped"][0]
    assert res["claims"] == gb.claims(gb.aggregate([a, b]))
    assert res["meta"]["rebuilt"]["git_commit"]
    out["json"].write_text(json.dumps({**stale, "per_seed": []}))
    with pytest.raises(SystemExit, match="per_seed"):
        gb.rebuild_from_json(out)


def test_claims_follow_the_numbers(gb, one_eval):
    agg = gb.aggregate([one_eval])
    for k in agg["classes"]:
        agg["classes"][k].update(recall=0.9, precision=0.7, most_correct=1.0)
    agg["classes"]["No gesture"].update(precision=0.95, recall=0.75, most_correct=0.9)
    assert all(c["holds"] for c in gb.claims(agg))
    # each statement broken alone, by one class: that statement, and only it, stops holding
    for k, change, broken in [("Left", {"recall": 0.5, "precision": 0.4}, 0),  # one class below 0.82 recall
                              ("Up", {"most_correct": 0.9}, 1),             # one class not 100 % mostly right
                              ("Down", {"precision": 0.95}, 2),             # one class precision > recall
                              ("No gesture", {"precision": 0.70}, 3),       # No gesture precision < recall
                              ("No gesture", {"most_correct": 0.80}, 4)]:   # No gesture stretches < 85 %
        one = copy.deepcopy(agg)
        one["classes"][k].update(change)
        assert [c["holds"] for c in gb.claims(one)] == [i != broken for i in range(5)], (k, change)


def test_page_has_the_thesis_table_beside_ours(gb, one_eval):
    res = gb.aggregate([one_eval])
    res.update(meta={"command": "python benchmarks/gesture.py", "git_commit": "0" * 40, "date": "today",
                     "machine": {"cpu": "cpu"}},
               seeds_finished=[0], schedule={"epochs": 1, "steps": 2, "batch_sequences": 25, "sequence_frames": 2000},
               data={"test_takes": 2, "test_minutes": 0.27, "idle_minutes": 0.1}, per_seed=[one_eval],
               figures={k: f"docs/results/gesture/{k}.png" for k in ("progress", "confusion", "timeline")})
    res["claims"] = gb.claims(res)
    text = gb.page(res)
    assert "| No gesture | 125 /" in text and "0.928" in text and "0.747" in text
    up = next(ln for ln in text.splitlines() if ln.startswith("| Up |"))      # our cells beside the thesis's
    for m in ("precision", "recall"):
        assert f"{res['classes']['Up'][f'{m}_across_seeds']['mean']:.3f}" in up
    for c in res["claims"]:                                                  # each statement's yes / no
        row = next(ln for ln in text.splitlines() if ln.startswith(f"| {c['claim']} |"))
        assert row.endswith(f"| {'yes' if c['holds'] else 'no'} |")
    assert "(gesture/progress.png)" in text and "holds here" in text
    assert f"| direct (thesis) | {one_eval['events']['strikes']} |" in text  # the behaviour-event rows
    assert "| 5-frame debounce (ours) |" in text
