"""benchmarks/sword_animation.py: aggregation over seeds, the registered statements and the page."""

from __future__ import annotations

import numpy as np
import pytest

from gfnn.sword.evaluate import TABLE_5_2


@pytest.fixture(scope="module")
def sb(bench_script):
    return bench_script("sword_animation")


def _eval(model, seed, pd, tip_share=30.0, block=0.5):
    shares = {"Sword tip": tip_share, "Left wrist": 9.0, "Right wrist": 8.0, "Left elbow": 6.0, "Right elbow": 5.5}
    return {"model": model, "seed": seed, "pose_difference_mean": pd, "pose_difference_sd": 0.2,
            "pose_difference_median": pd * 0.9, "one_step_mean": pd / 3, "block_rate": block, "rejected_frames": 0,
            "bones": {b: {"mean": s / 100 * pd, "ratio_pct": s, "joint": j} for (b, s), j in
                      zip(shares.items(), TABLE_5_2.values())},
            "rest_of_bones_max": {"mean": 0.01, "ratio_pct": 4.0}, "parameters": 1, "steps": 10}


def test_aggregate_and_statements(sb):
    rng = np.random.default_rng(0)
    evals = [_eval("gfnn", s, 0.40 + 0.01 * rng.normal()) for s in range(3)]
    evals += [_eval("mlp", s, 0.60 + 0.01 * rng.normal()) for s in range(3)]
    evals += [_eval("mann", s, v) for s, v in enumerate((0.35, 0.45, 0.50))]
    models = sb.aggregate(evals)
    assert set(models) == {"gfnn", "mlp", "mann"}
    assert np.isclose(models["gfnn"]["pose_difference_mean"], np.mean([e["pose_difference_mean"] for e in evals[:3]]))
    assert models["mlp"]["across_seeds"]["pose_difference_mean"]["n"] == 3
    cl = {c["claim"]: c for c in sb.claims(evals, models)}
    vs_mlp = next(c for k, c in cl.items() if "MLP" in k and k.startswith("GFNN 4x4x2 (thesis)"))
    vs_mann = next(c for k, c in cl.items() if "MANN" in k)
    assert vs_mlp["verdict"] == "reproduced" and vs_mlp["ci95"][1] < 1
    assert vs_mann["verdict"] == "inconclusive"            # seeds straddle the GFNN's
    order = next(c for c in cl.values() if c["rule"] == "order")
    assert order["verdict"] == "reproduced"
    # the sword tip no longer first: the order statement fails
    bad = [_eval("gfnn", s, 0.4, tip_share=7.0) for s in range(3)]
    cl2 = sb.claims(bad, sb.aggregate(bad))
    assert next(c for c in cl2 if c["rule"] == "order")["verdict"] == "not reproduced"
    # an elbow above a wrist, or a bone outside the table as large as the smallest in it: not reproduced
    for change in ({"bones": {"Left elbow": 9.5}}, {"rest": 5.5}):
        bad = [_eval("gfnn", s, 0.4) for s in range(3)]
        for e in bad:
            for b, share in change.get("bones", {}).items():
                e["bones"][b]["ratio_pct"] = share
            if "rest" in change:
                e["rest_of_bones_max"]["ratio_pct"] = change["rest"]
        order = next(c for c in sb.claims(bad, sb.aggregate(bad)) if c["rule"] == "order")
        assert order["verdict"] == "not reproduced", change


def test_smoothness_entry_uses_the_gfnn_with_the_penalty(sb, monkeypatch, tmp_path):
    kind, extra = sb.ENTRIES["gfnn_smooth"]
    assert kind == "gfnn" and extra == {"grid_smoothness": 10_000.0}
    assert set(sb.MATRIX) == {"gfnn", "mlp", "mann"}
    # the run trains with that penalty (and the plain GFNN without it)
    from types import SimpleNamespace

    import gfnn.sword.train as st

    seen = {}

    def fake_train(cfg, *a, **k):
        seen[cfg.model, cfg.grid_smoothness] = True
        raise KeyboardInterrupt                                # stop before the evaluation

    monkeypatch.setattr(st, "train_sword", fake_train)
    data = (SimpleNamespace(to_dict=dict, hash=lambda: "h"), {"train": [], "val": []})
    for entry in ("gfnn_smooth", "gfnn"):
        with pytest.raises(KeyboardInterrupt):
            sb.run_one(entry, 0, 10, tmp_path, 1, data)
    assert set(seen) == {("gfnn", 10_000.0), ("gfnn", 0.0)}


def test_rebuild_from_json_aggregates_the_stored_runs_again(sb, tmp_path, monkeypatch):
    """``--from-json``: the stored per-run records give the same models and claims, intervals of a
    quantity that cannot be negative are cut at 0 and marked on the page, and the rebuild is
    named after the original "Made by"."""
    import json

    evals = [_eval("gfnn", s, v) for s, v in enumerate((0.1, 0.2, 4.0))]       # wide: the interval reaches < 0
    evals += [_eval("mlp", s, 0.5 + 0.01 * s) for s in range(3)]
    models = sb.aggregate(evals)
    assert models["gfnn"]["across_seeds"]["pose_difference_mean"]["ci95"][0] == 0.0
    meta = sb.metadata([0, 1, 2])
    res = {"meta": meta, "schedule": {"steps": 10, "batch_size": 32, "thesis_steps": 300_000},
           "data": {"protocol": {"generator_hash": "h", "train_takes": 1, "test_takes": 1}, "protocol_hash": "p",
                    "train_frames": 1, "test_frames": 1, "fps": 30.0}, "thesis": sb.THESIS,
           "defence_reference": {"block_rate_recorded": 0.5, "block_rate_frozen": 0.1, "threatening_strikes": 2,
                                 "strikes": 3},
           "models": {}, "claims": [], "per_run": evals, "figures": {"histogram": "docs/results/x/histogram.png",
                                                                     "val_curves": "docs/results/x/val.png"}}
    js, pg = tmp_path / "s.json", tmp_path / "s.md"
    js.write_text(json.dumps(res))
    monkeypatch.setattr(sb, "ROOT", tmp_path)   # relative names in the printout
    assert sb.rebuild_from_json(js, pg) == 0
    out = json.loads(js.read_text())
    assert out["models"]["gfnn"]["pose_difference_mean"] == pytest.approx(np.mean([0.1, 0.2, 4.0]))
    assert [c["verdict"] for c in out["claims"]] == [c["verdict"] for c in sb.claims(evals, models)]
    assert out["meta"]["rebuilt"]["command"] and out["meta"]["command"] == meta["command"]
    text = pg.read_text()
    assert "[0.000\u2020, " in text and "cut there" in text and "were rebuilt from that JSON" in text
    empty = tmp_path / "e.json"
    empty.write_text(json.dumps({**res, "per_run": []}))
    with pytest.raises(SystemExit, match="per_run"):
        sb.rebuild_from_json(empty, pg)
