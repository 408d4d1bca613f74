"""The protocol's job plan, a tiny end-to-end job (train -> bake -> evaluate) and aggregation."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gfnn.locomotion.experiment import ENTRIES, Job, aggregate, plan, rolling_start_input, run_job
from gfnn.locomotion.claims import plateau_schedule, verdict
from gfnn.locomotion.report import write_report


def test_plan_puts_the_headline_runs_first_and_counts_the_protocol_seeds():
    jobs = plan()
    assert [(j.entry, j.seed, j.dataset) for j in jobs[:4]] == [
        ("gfnn_cubic_3x3", 0, "synthetic"), ("gfnn_cubic_3x3", 0, "dog"),
        ("mann8", 0, "synthetic"), ("mann8", 0, "dog")]
    per = {e: len({j.seed for j in jobs if j.entry == e}) for e in ENTRIES}
    assert per["gfnn_cubic_3x3"] == per["mann8"] == 6 and per["mann9"] == 3
    assert len(jobs) == 2 * (6 + 6 + 5 + 3 * 15) + 2 * 3  # 15 three-seed entries on both, 2 on `dog` only
    assert {j.dataset for j in jobs if j.entry in ("gfnn_cubic_3x3_env_mirror", "mann8_mirror")} == {"dog"}
    assert Job("dog", "mann8_mirror", 0, 10).config().mirror and not Job("dog", "mann8", 0, 10).config().mirror
    with pytest.raises(ValueError):
        plan(entries=["pfnn"])
    j = Job("synthetic", "gfnn_linear_7", 1, 1000)
    assert j.bake == 7 and j.trained_from().entry == "gfnn_cubic_3x3" and j.restructure


def test_tiny_job_trains_bakes_evaluates_and_aggregates(tmp_path, monkeypatch):
    over = dict(minutes=0.4, test_minutes=0.2, hidden=(8, 8), kde_n=300, val_every=0, checkpoint_every=0,
                log_every=0, progress=False)
    for entry in ("gfnn_linear_5", "mann8"):
        r = run_job(Job("synthetic", entry, 0, 3), tmp_path, free_minutes=0.02, free_seeds=(0,),
                    max_seconds=1.0, **over)
        assert np.isfinite(r["path"]["mean"]) and r["lap_time_s"] == pytest.approx(1.0)
    assert (tmp_path / "synthetic/gfnn_cubic_3x3/seed0/model.json").is_file()
    # the pruned entry is derived from the cubic run of the same seed, without training
    rp = run_job(Job("synthetic", "gfnn_cubic_3x3_pruned", 0, 3), tmp_path, free_minutes=0.02, free_seeds=(0,),
                 max_seconds=1.0, settings=("rolling",), **over)
    assert np.isfinite(rp["path"]["mean"])
    pr = json.loads((tmp_path / "synthetic/gfnn_cubic_3x3_pruned/seed0/run.json").read_text())
    bk = json.loads((tmp_path / "synthetic/gfnn_linear_5/seed0/run.json").read_text())
    src_model = str(tmp_path / "synthetic/gfnn_cubic_3x3/seed0/model.json")
    assert bk["derived_from"] == {"model": src_model, "how": "bake", "grid": 5, "mode": "linear"} and bk["steps"] == 3
    assert pr["derived_from"]["model"] == src_model and pr["derived_from"]["how"] == "prune" and pr["steps"] == 3
    from gfnn.io.modelfile import read_model_file as _rmf
    from gfnn.locomotion.experts import SUPPORT_THRESHOLD, blend_weights, trained_draw

    mass = np.abs(blend_weights(trained_draw(tmp_path / "synthetic/gfnn_cubic_3x3/seed0"))).mean(0)
    replaced = {int(e): v for e, v in pr["derived_from"]["replaced"].items()}
    assert set(replaced) == set(np.flatnonzero(mass < SUPPORT_THRESHOLD)) and all(v // 3 == 1 for v in replaced.values())
    (_, a_src), (h_pr, a_pr) = (_rmf(tmp_path / "synthetic/gfnn_cubic_3x3/seed0/model.json"),
                                _rmf(tmp_path / "synthetic/gfnn_cubic_3x3_pruned/seed0/model.json"))
    for e, v in replaced.items():
        assert np.array_equal(a_pr["model.layers.2.weight"][e], a_src["model.layers.2.weight"][v])
    assert h_pr["meta"]["pruned_from"]["replaced"] == pr["derived_from"]["replaced"]
    assert not (tmp_path / "synthetic/gfnn_cubic_3x3_pruned/seed0/data.npz").exists()
    # a derived model whose source schedule changed is made again, its evaluations kept aside
    prj = tmp_path / "synthetic/gfnn_cubic_3x3_pruned/seed0/run.json"
    prj.write_text(json.dumps({**pr, "steps": 2}))
    run_job(Job("synthetic", "gfnn_cubic_3x3_pruned", 0, 3), tmp_path, free_minutes=0.0, free_seeds=(0,),
            max_seconds=1.0, settings=("rolling",), **over)
    assert (prj.parent / "eval.stale-2" / "eval.json").is_file() and (prj.parent / "eval" / "eval.json").is_file()
    assert json.loads(prj.read_text())["steps"] == 3
    import shutil

    shutil.rmtree(prj.parent / "eval.stale-2")
    assert (tmp_path / "synthetic/gfnn_linear_5/seed0/eval/evaluation_lap.bvh").is_file()
    # every evaluation setting of the amended protocol, the headline one with the rolling start
    run_dir = tmp_path / "synthetic/mann8/seed0"
    ev = {k: json.loads((run_dir / f / "eval.json").read_text()) for k, f in
          (("rolling", "eval"), ("idle", "eval_idle"), ("limited", "eval_limited"))}
    assert {k: v["setting"] for k, v in ev.items()} == {k: k for k in ev}
    assert ev["limited"]["limits"] and not ev["rolling"]["limits"]
    x0 = rolling_start_input(run_dir / "data.npz")
    assert np.allclose(ev["rolling"]["start_input"], x0, atol=1e-5) and ev["idle"]["start_input"] is None
    assert "free_rollouts" not in ev["idle"] and len(ev["rolling"]["free_rollouts"]) == 1
    assert set(ev["rolling"]["start_test"]["reached_cm_s"]) == {"40", "60", "100", "150", "200", "250", "300"}
    # the grid-coordinate clamp is a GFNN setting: evaluated for the baked GFNN, not for MANN
    assert not (run_dir / "eval_clamped").exists()
    cl = json.loads((tmp_path / "synthetic/gfnn_linear_5/seed0/eval_clamped/eval.json").read_text())
    assert cl["setting"] == "clamped" and len(cl["gamma_support"]["lo"]) == 10
    # a fabricated second seed of the headline pair, to exercise the across-seed claims
    for entry, speed in (("gfnn_cubic_3x3", 30.0), ("mann8", 60.0)):
        d = tmp_path / "synthetic" / entry / "seed1" / "eval"
        d.mkdir(parents=True)
        ev = {"path": {"median": 1, "mean": 2, "sd": 3}, "speed": {"median": 1, "mean": speed, "sd": 3},
              "completed": True, "lap_time_s": 95.0, "report": {"diverged": False}}
        (d / "eval.json").write_text(json.dumps(ev))
    (tmp_path / "synthetic/gfnn_cubic_3x3/seed0/eval").mkdir()     # trained as the bake's source only
    (tmp_path / "synthetic/gfnn_cubic_3x3/seed0/eval/eval.json").write_text(json.dumps(
        {**ev, "speed": {"median": 1, "mean": 34.0, "sd": 3}}))
    (tmp_path / "synthetic/mann8/seed0/eval/eval.json").write_text(json.dumps(
        {**ev, "speed": {"median": 1, "mean": 80.0, "sd": 3}}))
    res = aggregate(tmp_path, datasets=("synthetic",))
    m = res["datasets"]["synthetic"]["models"]
    assert set(m) == {"gfnn_cubic_3x3", "gfnn_cubic_3x3_pruned", "gfnn_linear_5", "mann8"}
    assert m["gfnn_cubic_3x3"]["speed_mean"] == pytest.approx(32.0) and m["mann8"]["seeds"] == [0, 1]
    assert m["mann8"]["speed_mean_sd_across_seeds"] == pytest.approx(np.std([80, 60], ddof=1))
    r0 = m["gfnn_linear_5"]["runs"][0]                            # its one free rollout's rejected frames
    assert r0["free_rejected"]["n"] == 1 and r0["free_rejected"]["mean"] >= 0
    assert r0["free_rejected"]["per_rollout"] == [r0["free_rejected"]["mean"]]
    assert isinstance(r0["lap_rejected"], int) and r0["lap_rejected"] >= 0   # the lap's own count
    assert m["mann8"]["runs"][1]["lap_rejected"] is None          # the fabricated lap report has none
    assert m["mann8"]["runs"][1]["free_rejected"] is None         # a fabricated evaluation has none
    c = res["datasets"]["synthetic"]["claims"]["speed_mean_ratio_gfnn_over_mann8"]
    assert c["ratio"] == pytest.approx(32.0 / 70.0) and c["thesis"] == pytest.approx(32.2 / 67.6)
    # the lost-path share of each run comes from its lap npz: a fabricated lap half over 3 m off
    lap = tmp_path / "synthetic/mann8/seed0/eval/evaluation_lap.npz"
    assert lap.is_file()
    z = dict(np.load(lap))
    pe = z["path_error"].astype(np.float64)
    pe[: len(pe) // 2] = 500.0
    pe[-1] = np.nan                                            # a NaN root counts as lost
    np.savez(lap, **{**z, "path_error": pe})
    res2 = aggregate(tmp_path, datasets=("synthetic",))
    r0 = res2["datasets"]["synthetic"]["models"]["mann8"]["runs"][0]
    assert r0["path_lost_fraction"] == pytest.approx((len(pe) // 2 + 1) / len(pe))
    assert res2["datasets"]["synthetic"]["claims"]["speed_mean_ratio_gfnn_over_mann8"]["lost_runs"] == 1
    np.savez(lap, **z)
    assert res["datasets"]["synthetic"]["generator_config_hashes"]
    (tmp_path / "res").mkdir()
    kde = {"n_original": 100, "n_restructured": 300, "n_distinct": 60, "distinct_fraction": 0.6,
           "max_over_min_probability": 9.0}
    (tmp_path / "res" / "locomotion_data.json").write_text(json.dumps(
        {"synthetic": {"kde": kde, "contact_reference": {"0-50": {"frames": 5, "duty": [0.5, 0.5, 0.5, 0.5]}}},
         "command": "test", "seeds": {"synthetic": 0}, "machine": {"cpu": "x"}}))   # provenance is no dataset
    out = write_report(tmp_path, tmp_path / "res" / "locomotion.json", tmp_path / "docs" / "results" / "loc.md",
                       datasets=("synthetic",), lap_seconds=1.0)
    page = (tmp_path / "docs" / "results" / "loc.md").read_text()
    assert "gfnn_cubic_3x3" in page and "lower mean speed error than MANN 8" in page
    # the thesis's claims side by side at the top, before the dataset sections, ours left out
    glance = page.split("## The thesis's claims at a glance")[1].split("## Dataset")[0]
    assert "| a: GFNN cubic lower mean speed error than MANN 8 | 0.476 | " in glance
    assert "**reproduced**, size" in glance and "ours:" not in glance and "descriptive" not in glance
    assert "| d: restructuring helps GFNN and hurts MANN 8 | | no runs yet" in glance
    # the motion-quality row names the lap's rejected frames and each free rollout's
    row = next(r for r in page.splitlines() if r.startswith("| gfnn_linear_5 | 0 | ") and "%" in r)
    lin = m["gfnn_linear_5"]["runs"][0]
    assert row.endswith(f" ({lin['lap_rejected']}) | {lin['free_rejected']['per_rollout'][0]} |")
    d = out["datasets"]["synthetic"]
    # SPEC: the JSON names its command and seeds; the thesis's six-seed figures stand beside ours
    assert out["command"] == f"gfnn locomotion report --root {tmp_path}" and out["seeds"]["synthetic"]["mann8"] == [0, 1]
    assert "mann8 path 8.5 +- 1.3 cm, speed 64.9 +- 13.9 cm/s" in page
    # protocol §7's window check: the evaluated runs recorded it, the fabricated evaluations did not
    win = d["speed_windows"]
    assert set(win["runs"]) == {"gfnn_linear_5 seed 0", "gfnn_cubic_3x3_pruned seed 0"} and win["of"] > 2
    w = win["runs"]["gfnn_linear_5 seed 0"]
    assert w["1s"] == pytest.approx(m["gfnn_linear_5"]["runs"][0]["speed"]["mean"]) and w["0.5s"] != w["2s"]
    assert "### Speed-window sensitivity (protocol §7)" in page and f"| gfnn_linear_5 seed 0 | {w['0.5s']:.1f} |" in page
    # the speed error by requested-speed band, from each run's lap npz: also mann8 seed 0 (its eval.json
    # fabricated, its lap real), not the runs without a lap; shares summing to one
    sb = d["speed_bands"]
    assert set(sb["runs"]) == set(win["runs"]) | {"mann8 seed 0"} and sb["of"] == win["of"]
    bands = sb["runs"]["gfnn_linear_5 seed 0"]
    assert sum(b["error_share"] for b in bands) == pytest.approx(1.0)
    assert sum(b["frames"] for b in bands) == pytest.approx(1.0)
    assert "### Speed error by requested-speed band" in page
    assert next(r for r in page.splitlines() if r.startswith("| gfnn_linear_5 seed 0 | ") and "%)" in r)
    # two seeds each: a real verdict; ratio CI entirely below 1 here
    assert d["claims"]["speed_mean_ratio_gfnn_over_mann8"]["verdict"] == "reproduced"
    # claim (c) needs >= 3 seeds per model (protocol amendment): 2 is not enough
    assert d["claims"]["speed_seed_sd_ratio_gfnn_over_mann8"]["verdict"] == "insufficient seeds"
    assert d["excluded"] == [] and len(d["data_fingerprints"]) == 1   # one dataset, one data
    # the trained seed-0 runs and the bake (via its cubic source); the fabricated seed-1 runs have no data
    assert sorted(v for vs in d["data_fingerprints"].values() for v in vs) == [
        "gfnn_cubic_3x3/seed0", "gfnn_cubic_3x3_pruned/seed0", "gfnn_linear_5/seed0", "mann8/seed0"]
    assert d["data_classes"] == [{"fingerprints": list(d["data_fingerprints"]), "sketched": True}]
    assert d["schedule"]["S"] is None and d["figures"]["speed"].endswith("locomotion_synthetic_speed.png")
    assert (tmp_path / "docs" / "images" / "locomotion_synthetic_speed.png").is_file()
    rows = out["table_4_1"]["rows"]
    assert set(rows) >= {"gfnn_cubic_3x3", "gfnn_linear_3", "gfnn_linear_11", "mann8", "mann9"}
    assert rows["mann9"]["model"] == "untrained" and rows["mann8"]["model"] == "seed0"
    assert rows["mann9"]["parameters"] == 4_958_688                           # the thesis's architecture
    # the plain linear row is the layout without duplicated weights, the ":cells" row the other
    assert rows["gfnn_linear_3"]["weight_mib"] < rows["gfnn_linear_3:cells"]["weight_mib"]
    assert "| mann9 | untrained |" in page
    # interleaved rounds: every model timed in each of the 5 rounds, ratios per round to MANN 8's
    assert all(len(r["ms_numpy_rounds"]) == len(r["ms_torch_rounds"]) == 5 for r in rows.values())
    c = rows["gfnn_cubic_3x3"]
    assert c["numpy_vs_mann8_rounds"] == pytest.approx(
        [a / b for a, b in zip(c["ms_numpy_rounds"], rows["mann8"]["ms_numpy_rounds"])])
    assert "(" in page.split("| gfnn_cubic_3x3 | seed0 |")[1].split("\n")[0]   # the range over rounds
    assert "## Table 4-1, measured" in page and json.loads((tmp_path / "res" / "locomotion.json").read_text())
    crowd = out["crowd"]["rows"]["gfnn_cubic_3x3"]
    assert 0 < crowd["nrmse_normalised_vs_float32"] < 0.05 and crowd["characters_per_frame"] > 0
    assert np.isfinite(crowd["lap_bf16"]["path_mean"]) and "## Crowd runtime on the trained models" in page
    assert "| synthetic | 100 | 300 | 60 | 0.60 | 9 |" in page
    sett = out["settings"]["synthetic"]
    assert set(sett["mann8"]) >= {"rolling", "idle", "limited"} and "clamped" not in sett["mann8"]
    assert sett["gfnn_linear_5"]["clamped"]["runs"] == 1 and "start_test_seed0" in sett["gfnn_linear_5"]
    assert "### Evaluation settings side by side" in page and "**Standstill start test**" in page
    assert "| mann8 | limited | 0 |" in page
    te = d["test_error_by_speed"]["gfnn_cubic_3x3"]
    assert te["all"]["n"] == sum(v["n"] for k, v in te.items() if k != "all") and np.isfinite(te["all"]["mean"])
    # expert usage: the trained grids and MANN (not the bakes), over the draw each trained on
    assert set(d["expert_usage"]) == {"gfnn_cubic_3x3 seed 0", "mann8 seed 0"}
    um = d["expert_usage"]["mann8 seed 0"]
    assert um["kind"] == "mann" and um["experts"] == 8 and sum(um["mean_weight"]) == pytest.approx(1.0)
    assert um["examples"] == len(np.load(tmp_path / "synthetic/mann8/seed0/data.npz")["x_train"])  # not restructured
    assert "*MANN for comparison" in page
    u = d["expert_usage"]["gfnn_cubic_3x3 seed 0"]
    assert u["examples"] == 300 and len(u["mean_weight"]) == 9
    assert sum(u["mean_weight"]) >= 1.0 - 1e-6                  # partition of unity, negative lobes add
    assert sum(u["dominant_share"]) == pytest.approx(1.0)
    # signed weights: a partition of unity again (the |w| above sum to more), lobes below zero
    assert sum(u["signed_mean_weight"]) == pytest.approx(1.0)
    assert all(abs(m) <= a + 1e-12 for m, a in zip(u["signed_mean_weight"], u["mean_weight"]))
    assert max(u["negative_share"]) > 0 and all(0 <= q <= 1 for q in u["negative_share"])
    assert all(x <= 1 + 1e-9 for x in u["max_weight"]) and max(u["max_weight"]) > 0.5
    assert min(um["negative_share"]) == 0 == max(um["negative_share"])           # a softmax is never negative
    assert um["signed_mean_weight"] == pytest.approx(um["mean_weight"])
    assert "*GFNN grids, signed weights*" in page
    from gfnn.io.modelfile import read_model_file

    _, arrs = read_model_file(tmp_path / "synthetic/gfnn_cubic_3x3/seed0/model.json")
    W = arrs["model.layers.2.weight"]
    assert u["layers"]["model.layers.2.weight"]["norms"] == pytest.approx(np.linalg.norm(W.reshape(9, -1), axis=1))
    assert u["layers"]["model.layers.2.weight"]["init_norm"] == pytest.approx(np.sqrt(2 * 8 * W.shape[2] / (8 + W.shape[2])))
    assert all(-1.0 <= v["spearman"] <= 1.0 for v in u["layers"].values())
    assert u["gradient_batches"] == 200 and u["l2_coefficient"] > 0
    assert all(np.isfinite(r) and r > 0 for v in u["layers"].values() for r in v["data_over_l2_gradient"])
    from gfnn.locomotion.experts import expert_usage

    rj = tmp_path / "synthetic/gfnn_cubic_3x3/seed0/run.json"
    run = json.loads(rj.read_text())
    rj.write_text(json.dumps({**run, "config": {**run["config"], "l2": 2 * run["config"]["l2"]}}))
    u2 = expert_usage(rj.parent)                                 # the same seeded batches, twice the L2 pull
    assert u2["layers"]["model.layers.2.weight"]["data_over_l2_gradient"] == pytest.approx(
        np.array(u["layers"]["model.layers.2.weight"]["data_over_l2_gradient"]) / 2, rel=1e-5)
    rj.write_text(json.dumps(run))
    assert "### Expert usage and weight growth" in page and "| gfnn_cubic_3x3 seed 0 |" in page
    # the report's usage is kept in the run folder and reused until the run's files change
    import gfnn.locomotion.experts as ex

    assert (rj.parent / ex.USAGE_CACHE).is_file()
    with monkeypatch.context() as mp:
        mp.setattr(ex, "expert_usage", lambda *a, **k: pytest.fail("recomputed an unchanged run"))
        assert ex.cached_expert_usage(rj.parent) == json.loads((rj.parent / ex.USAGE_CACHE).read_text())["value"]
    rj.write_text(json.dumps({**run, "config": {**run["config"], "l2": 2 * run["config"]["l2"]}}))
    assert ex.cached_expert_usage(rj.parent)["layers"]["model.layers.2.weight"]["data_over_l2_gradient"] == pytest.approx(
        u2["layers"]["model.layers.2.weight"]["data_over_l2_gradient"], rel=1e-6)
    rj.write_text(json.dumps(run))
    # the run ledger beside the JSON: on a machine without the run folders the same results come back
    from gfnn.locomotion.ledger import load_ledger

    led = load_ledger(tmp_path / "res" / "locomotion_runs.json")
    assert set(led) == {"synthetic/gfnn_cubic_3x3/seed0", "synthetic/gfnn_cubic_3x3/seed1",
                        "synthetic/gfnn_cubic_3x3_pruned/seed0", "synthetic/gfnn_linear_5/seed0",
                        "synthetic/mann8/seed0", "synthetic/mann8/seed1"}
    assert set(led["synthetic/gfnn_linear_5/seed0"]["settings"]) == {"rolling", "idle", "limited", "clamped"}
    assert led["synthetic/gfnn_linear_5/seed0"]["start_test"] == out["settings"]["synthetic"]["gfnn_linear_5"]["start_test_seed0"]
    assert led["synthetic/gfnn_linear_5/seed0"]["data_fingerprint"] == led["synthetic/gfnn_cubic_3x3/seed0"]["data_fingerprint"]
    ident = led["synthetic/gfnn_cubic_3x3/seed0"]["data_identity"]
    assert ident["examples"] and set(ident["sketch"]) == {"x_train", "y_train", "x_test", "y_test"}
    assert led["synthetic/mann8/seed1"]["data_identity"] is None     # a fabricated run without data
    assert led["synthetic/gfnn_linear_5/seed0"]["data_identity"] is None  # a bake: its source's, kept once
    out = json.loads((tmp_path / "res" / "locomotion.json").read_text())   # as written (NaN -> null)
    d = out["datasets"]["synthetic"]
    write_report(tmp_path / "elsewhere", tmp_path / "res" / "locomotion.json",
                 tmp_path / "docs" / "results" / "loc.md", datasets=("synthetic",), lap_seconds=1.0)
    out2 = json.loads((tmp_path / "res" / "locomotion.json").read_text())
    d2 = out2["datasets"]["synthetic"]
    assert d2["models"] == d["models"] and d2["claims"] == d["claims"] and out2["settings"] == out["settings"]
    assert d2["data_fingerprints"] == d["data_fingerprints"] and out2["table_4_1"] == out["table_4_1"]
    assert d2["data_classes"] == d["data_classes"]                   # the sketches come back from the ledger
    assert d2["expert_usage"] == d["expert_usage"] and d2["test_error_by_speed"] == d["test_error_by_speed"]
    items = out2["carried"]["items"]
    assert set(items["synthetic"]["expert_usage"]) == {"gfnn_cubic_3x3 seed 0", "mann8 seed 0"}
    assert set(items["all"]) == {"table_4_1", "crowd"} and items["synthetic"]["figures"] == {
        "speed": out["git_commit"], "path": out["git_commit"]}
    assert "**Carried.**" in (tmp_path / "docs" / "results" / "loc.md").read_text()
    # a carried item keeps the commit that measured it, report after report
    prev = json.loads((tmp_path / "res" / "locomotion.json").read_text())
    prev["git_commit"] = "f" * 40
    (tmp_path / "res" / "locomotion.json").write_text(json.dumps(prev))
    write_report(tmp_path / "elsewhere", tmp_path / "res" / "locomotion.json", tmp_path / "docs" / "results" / "loc.md",
                 datasets=("synthetic",), table41=False, lap_seconds=1.0)
    out3 = json.loads((tmp_path / "res" / "locomotion.json").read_text())
    assert out3["carried"]["items"] == items and out3["table_4_1"] == out["table_4_1"]


def test_plateau_schedule_follows_the_protocol_rule():
    def curve(f):
        return [(s, f(s)) for s in range(5_000, 300_001, 5_000)]

    fast = curve(lambda s: 10.0 + 100.0 * np.exp(-s / 10_000))   # flat (< 1 %) from about 75 000
    slow = curve(lambda s: 10.0 + 100.0 * np.exp(-s / 30_000))
    r_fast, r_both = plateau_schedule([fast]), plateau_schedule([fast, slow])
    assert r_fast["S"] == 75_000 and r_both["S"] > r_fast["S"]
    s = r_both["S"]  # the rule holds at S for both curves and fails at S - 25 000 for one
    for c in (fast, slow):
        m = dict(c)
        assert min(v for t, v in c if s < t <= s + 50_000) > 0.99 * m[s]
    assert any(min(v for t, v in c if s - 25_000 < t <= s + 25_000) <= 0.99 * dict(c)[s - 25_000]
               for c in (fast, slow))
    assert plateau_schedule([curve(lambda s: 1e6 / s)])["S"] is None   # never flat within 300 000
    assert plateau_schedule([fast[:10]])["S"] is None                   # too short to judge
    assert plateau_schedule([])["S"] is None


def test_plateau_schedule_ignores_a_diverged_window():
    c = [(s, 10.0) for s in range(5_000, 300_001, 5_000)]
    assert plateau_schedule([c])["S"] == 25_000
    c2 = [(s, float("nan") if s == 40_000 else v) for s, v in c]
    assert plateau_schedule([c2])["S"] == 50_000   # windows touching the NaN at 40 000 fail


def test_claims_d_e_and_the_combined_verdict():
    from gfnn.locomotion.claims import extra_claims, judge

    def runs(*means):
        return {"runs": [{"speed": {"mean": m}, "path": {"mean": 1.0}} for m in means]}

    models = {"gfnn_cubic_3x3": runs(30, 31, 32), "gfnn_cubic_3x3_norestruct": runs(40, 41, 42),
              "mann8": runs(60, 70, 65), "mann8_restruct": runs(80, 85, 90),
              **{f"gfnn_linear_{n}": runs(45 - n, 46 - n, 47 - n) for n in (3, 5, 7, 9, 11)}}
    c = judge(extra_claims(models))
    assert c["speed_mean_ratio_gfnn_restruct_over_norestruct"]["verdict"] == "reproduced"
    assert c["speed_mean_ratio_mann8_restruct_over_mann8"]["verdict"] == "reproduced"
    assert c["speed_mean_ratio_linear11_over_linear3"]["verdict"] == "reproduced"
    assert c["e_combined"]["verdict"] == "reproduced"
    # the paired reading beside (e): each bake over its own cubic seed, an interval and no verdict
    seeded = {e: {"runs": [{**r, "seed": k} for k, r in enumerate(m["runs"])]} for e, m in models.items()}
    seeded["gfnn_linear_3"]["runs"] = seeded["gfnn_linear_3"]["runs"][1:]          # seeds 1, 2 only
    cp = judge(extra_claims(seeded))
    pr = cp["speed_mean_ratio_linear3_over_cubic_paired"]
    assert pr["verdict"] == "descriptive (no pre-registered rule)" and pr["seeds"] == [[1, 2], [1, 2]]
    assert pr["ratio"] == pytest.approx((43 + 44) / (31 + 32))
    assert set(cp["e_combined"]["parts"]) == {f"speed_mean_ratio_linear{n}_over_cubic" for n in (3, 5, 7, 9, 11)} | {
        "speed_mean_ratio_linear11_over_linear3"}                              # the paired reading is no part of it
    models["gfnn_linear_11"] = runs(20, 21, 22)        # better than cubic: (e) fails
    c = judge(extra_claims(models))
    assert c["speed_mean_ratio_linear11_over_cubic"]["verdict"] == "not reproduced"
    assert c["e_combined"]["verdict"] == "not reproduced"
    del models["gfnn_linear_5"]                        # a missing part, the rest reproduced
    models["gfnn_linear_11"] = runs(34, 35, 36)
    assert judge(extra_claims(models))["e_combined"]["verdict"] == "insufficient seeds"
    # the fitted-axes entry (ours): compared with MANN 8 and with the thesis's axes
    assert "speed_mean_ratio_fit_over_mann8" not in extra_claims(models)
    models["gfnn_cubic_3x3_fit"] = runs(20, 21, 22)
    c = judge(extra_claims(models))
    assert c["speed_mean_ratio_fit_over_mann8"]["verdict"] == "reproduced"
    assert c["speed_mean_ratio_fit_over_cubic"]["verdict"] == "reproduced" and c["speed_mean_ratio_fit_over_cubic"]["thesis"] is None
    assert c["path_mean_ratio_fit_over_mann8"]["verdict"] == "reproduced"      # equal path errors
    assert c["path_mean_ratio_fit_over_cubic"]["verdict"] == "not reproduced"  # ratio 1: not lower
    sd = c["speed_seed_sd_ratio_fit_over_mann8"]                                 # as claim (c): >= 3 seeds
    assert sd["min_seeds"] == 3 and sd["ratio"] == pytest.approx(1 / 5)
    six = {**models, "gfnn_cubic_3x3_fit": runs(20, 20.5, 21, 20.2, 20.7, 20.4), "mann8": runs(40, 80, 60, 90, 50, 70)}
    assert judge(extra_claims(six))["speed_seed_sd_ratio_fit_over_mann8"]["verdict"] == "reproduced"
    models["gfnn_cubic_3x3_fit"] = runs(20, 21)
    assert judge(extra_claims(models))["speed_seed_sd_ratio_fit_over_mann8"]["verdict"] == "insufficient seeds"
    # the direction-envelope entry (ours) by the same rules, under its own keys
    assert not [k for k in extra_claims(models) if "_env_" in k]
    models["gfnn_cubic_3x3_env"] = runs(40, 41, 42)
    c = judge(extra_claims(models))
    assert c["speed_mean_ratio_env_over_cubic"]["verdict"] == "not reproduced"  # worse than the thesis's axes
    assert c["speed_mean_ratio_env_over_mann8"]["verdict"] == "reproduced"
    assert c["speed_mean_ratio_env_over_cubic"]["ratio"] == pytest.approx(41 / 31)
    assert c["speed_mean_ratio_fit_over_cubic"]["ratio"] == pytest.approx(20.5 / 31)  # _fit unchanged beside it
    # the mirrored pair: the envelope on mirrored takes against MANN 8 on mirrored takes and the envelope
    models["gfnn_cubic_3x3_env_mirror"], models["mann8_mirror"] = runs(20, 21, 22), runs(60, 70, 65)
    c = judge(extra_claims(models))
    assert c["speed_mean_ratio_envmirror_over_mann8mirror"]["verdict"] == "reproduced"
    assert c["speed_mean_ratio_envmirror_over_env"]["ratio"] == pytest.approx(21 / 41)
    assert "mirrored" in c["speed_mean_ratio_envmirror_over_mann8mirror"]["claim"]


def test_verdict_rules():
    assert verdict([0.4, 0.6], "below1", 3, 3) == "reproduced"
    assert verdict([1.0, 1.4], "below1", 3, 3) == "not reproduced"
    assert verdict([0.8, 1.2], "below1", 3, 3) == "inconclusive"
    assert verdict([0.4, 0.6], "below1", 1, 3) == "insufficient seeds"
    assert verdict([0.9, 1.1], "within", 6, 6) == "reproduced"
    assert verdict([1.3, 1.6], "within", 6, 6) == "not reproduced"
    assert verdict([1.1, 1.4], "within", 6, 6) == "inconclusive"
    assert verdict([1.1, 1.4], "above1", 3, 3) == "reproduced"
    with pytest.raises(ValueError):
        verdict([0, 1], "sideways", 3, 3)
    # boundaries: "below" is strict, "within" inclusive, infinite bounds are bounds, NaN is not
    assert verdict([0.5, 1.0], "below1", 3, 3) == "inconclusive"
    assert verdict([1.0, 1.2], "below1", 3, 3) == "not reproduced"
    assert verdict([0.8, 1.25], "within", 3, 3) == "reproduced"
    assert verdict([0.5, 1.0], "above1", 3, 3) == "not reproduced"
    assert verdict([1.0, 1.5], "above1", 3, 3) == "inconclusive"
    assert verdict([0.2, float("inf")], "below1", 3, 3) == "inconclusive"
    assert verdict([float("nan"), 0.5], "below1", 3, 3) == "inconclusive"
    assert verdict([0.2, 0.5], "below1", 2, 3, min_seeds=3) == "insufficient seeds"


def test_train_groups_trains_seeds_together_then_jobs_only_evaluate(tmp_path):
    from gfnn.locomotion.experiment import train_groups

    over = dict(minutes=0.4, test_minutes=0.2, hidden=(8, 8), kde_n=300, val_every=0, checkpoint_every=0,
                log_every=0, progress=False)
    jobs = plan(datasets=("synthetic",), entries=["gfnn_linear_3"], seeds=(0, 1), steps=2)
    done = train_groups(jobs, tmp_path, **over)
    assert done == [("synthetic", "gfnn_cubic_3x3", [0, 1])]
    for s in (0, 1):
        run = json.loads((tmp_path / f"synthetic/gfnn_cubic_3x3/seed{s}/run.json").read_text())
        assert run["ensemble"] == [0, 1] and run["steps"] == 2
    assert train_groups(jobs, tmp_path, **over) == []          # nothing left to train
    r = run_job(jobs[0], tmp_path, free_minutes=0.0, max_seconds=0.5, **over)
    assert np.isfinite(r["path"]["mean"])


def test_setting_name_looks_up_the_protocol_settings():
    from gfnn.locomotion.experiment import EVAL_SETTINGS, setting_name

    for name, st in EVAL_SETTINGS.items():
        assert setting_name(st.start, st.limits, st.clamp) == name
    # a combination the protocol lacks gets a descriptive label, never a protocol name
    assert setting_name("idle", True, True) == "idle+limits+clamped"
    assert setting_name("rolling", True, True) not in EVAL_SETTINGS


def test_ledger_merge_replaces_a_run_whole_and_load_names_the_bad_field(tmp_path):
    from gfnn.locomotion.ledger import load_ledger, merge, run_key, save_ledger

    def run(seed, settings):
        return {"dataset": "dog", "entry": "mann8", "seed": seed, "steps": 10,
                "settings": {s: {"seed": seed, "path": {"mean": v}, "speed": {"mean": v}} for s, v in settings.items()}}

    old = {run_key("dog", "mann8", 0): run(0, {"rolling": 1.0, "idle": 2.0}), run_key("dog", "mann8", 1): run(1, {"rolling": 3.0})}
    new = {run_key("dog", "mann8", 0): run(0, {"rolling": 5.0})}            # re-trained here: idle not yet evaluated
    m = merge(old, new)
    assert set(m["dog/mann8/seed0"]["settings"]) == {"rolling"} and m["dog/mann8/seed1"] == old["dog/mann8/seed1"]
    # a local run equal to the ledger's but for its stamp keeps the first stamp; a changed one takes its own
    stamped = {k: {**r, "recorded": {"commit": "first", "date": "d0"}} for k, r in old.items()}
    again = {k: {**r, "recorded": {"commit": "now", "date": "d1"}, "steps": np.int64(10)} for k, r in old.items()}
    again["dog/mann8/seed1"]["settings"] = {"rolling": {"seed": 1, "path": {"mean": 4.0}, "speed": {"mean": 4.0}}}
    m2 = merge(stamped, again)
    assert m2["dog/mann8/seed0"]["recorded"] == {"commit": "first", "date": "d0"}
    assert m2["dog/mann8/seed1"]["recorded"] == {"commit": "now", "date": "d1"}
    assert m2["dog/mann8/seed0"]["settings"] == old["dog/mann8/seed0"]["settings"]
    f = save_ledger(tmp_path / "runs.json", m)
    assert load_ledger(f) == m and load_ledger(tmp_path / "absent.json") == {}
    bad = json.loads(f.read_text())
    bad["runs"]["dog/mann8/seed1"]["settings"]["rolling"]["speed"] = {"median": 1.0}
    f.write_text(json.dumps(bad))
    with pytest.raises(ValueError, match=r"runs.json: run 'dog/mann8/seed1', setting 'rolling': field 'speed'"):
        load_ledger(f)
    bad["runs"]["dog/mann8/seed1"]["seed"] = 2
    f.write_text(json.dumps(bad))
    with pytest.raises(ValueError, match="records dataset/entry/seed dog/mann8/2"):
        load_ledger(f)
    f.write_text("{")
    with pytest.raises(ValueError, match="not JSON"):
        load_ledger(f)
    # a non-finite lap mean is stored as null: it loads, and the entry's mean is NaN, not a crash
    m["dog/mann8/seed1"]["settings"]["rolling"]["speed"]["mean"] = float("nan")
    for r in m.values():
        r["settings"]["rolling"].update(completed=True, steps=10)
    save_ledger(f, m)
    res = aggregate(None, datasets=("dog",), runs=load_ledger(f))
    assert np.isnan(res["datasets"]["dog"]["models"]["mann8"]["speed_mean"])
    assert res["datasets"]["dog"]["models"]["mann8"]["path_mean"] == pytest.approx(4.0)


def test_a_speed_claim_with_a_run_that_lost_the_path_is_not_interpretable():
    from gfnn.locomotion.claims import NOT_INTERPRETABLE, extra_claims, judge

    def runs(*means, lost=0.0):
        return {"runs": [{"speed": {"mean": m}, "path": {"mean": 1.0}, "path_lost_fraction": lost} for m in means]}

    models = {"gfnn_cubic_3x3": runs(30, 31, 32), "mann8": runs(60, 70, 65),
              "gfnn_cubic_3x3_env": runs(20, 21, 22)}
    c = judge(extra_claims(models))
    assert c["speed_mean_ratio_env_over_mann8"]["verdict"] == "reproduced"
    models["gfnn_cubic_3x3_env"] = runs(20, 21, 22, lost=0.75)   # three quarters of the lap > 3 m off
    c = judge(extra_claims(models))
    assert c["speed_mean_ratio_env_over_mann8"]["verdict"] == NOT_INTERPRETABLE
    assert c["speed_mean_ratio_env_over_mann8"]["lost_runs"] == 3
    assert c["path_mean_ratio_env_over_mann8"]["verdict"] == "reproduced"    # path claims keep their rule
    assert "lost_runs" not in c["path_mean_ratio_env_over_mann8"]
    models["gfnn_cubic_3x3_env"] = runs(20, 21, 22, lost=0.05)   # brief excursions do not count
    assert judge(extra_claims(models))["speed_mean_ratio_env_over_mann8"]["verdict"] == "reproduced"
    # claim (e) combined: one lost bake makes the whole claim not interpretable
    models.update({f"gfnn_linear_{n}": runs(45 - n, 46 - n, 47 - n) for n in (3, 5, 7, 9, 11)})
    assert judge(extra_claims(models))["e_combined"]["verdict"] == "reproduced"
    models["gfnn_linear_7"] = runs(38, 39, 40, lost=0.5)
    assert judge(extra_claims(models))["e_combined"]["verdict"] == NOT_INTERPRETABLE
    # the clamped secondary: a lost clamped lap makes its speed claims, not its path claim, uninterpretable
    from gfnn.locomotion.claims import clamped_claims
    cc = clamped_claims({"gfnn_cubic_3x3": runs(10, 11, 12, lost=0.24)}, models)
    assert cc["speed_mean_ratio_gfnn_over_mann8"]["verdict"] == NOT_INTERPRETABLE
    assert cc["path_mean_ratio_gfnn_over_mann8"]["verdict"] != NOT_INTERPRETABLE
    # a record reconstructed without its lap frames carries the lost-path verdict alone
    recon = {"runs": [{"speed": {"mean": m}, "path": {"mean": 1.0}, "path_lost_fraction": None, "path_lost": lost}
                      for m, lost in ((10, False), (11, True), (12, False))]}
    cc = clamped_claims({"gfnn_cubic_3x3": recon}, models)
    assert cc["speed_mean_ratio_gfnn_over_mann8"]["lost_runs"] == 1
    assert cc["speed_mean_ratio_gfnn_over_mann8"]["verdict"] == NOT_INTERPRETABLE
    for r in recon["runs"]:
        r["path_lost"] = False
    assert clamped_claims({"gfnn_cubic_3x3": recon}, models)["speed_mean_ratio_gfnn_over_mann8"]["lost_runs"] == 0


def test_the_smoothness_entry_trains_the_thesis_gfnn_with_lambda_s_and_is_judged_like_the_l2_one():
    """Amendment 2026-12-20 08:39: gfnn_cubic_3x3 with grid_smoothness = 100 and nothing else
    changed; judged on free-control rejections against gfnn_cubic_3x3 and on the lap against
    MANN 8 (the thesis's L2: the penalty has no MANN counterpart)."""
    from gfnn.locomotion.claims import extra_claims, judge
    from gfnn.locomotion.experiment import ENTRY_CONFIG, Job
    from gfnn.locomotion.train import LocomotionTrainConfig

    smooth, plain = Job("dog", "gfnn_cubic_3x3_smooth", 0, 10).config(), Job("dog", "gfnn_cubic_3x3", 0, 10).config()
    assert smooth.grid_smoothness == 100.0 and plain.grid_smoothness == 0.0
    assert {**smooth.to_dict(), "grid_smoothness": 0.0} == plain.to_dict()      # the only difference
    assert smooth.train_config().grid_smoothness == 100.0 and smooth.train_config().l2 == 1.0
    assert set(ENTRY_CONFIG["gfnn_cubic_3x3_smooth"]) == {"grid_smoothness"}
    strong = Job("dog", "gfnn_cubic_3x3_smooth1e4", 0, 10).config()     # amendment 11:34: 100 times lambda_s
    assert {**strong.to_dict(), "grid_smoothness": 100.0} == smooth.to_dict() and strong.grid_smoothness == 1e4
    with pytest.raises(ValueError, match="grid_smoothness .* needs the gfnn model"):
        LocomotionTrainConfig(model="mann8", grid_smoothness=1.0)

    def runs(speeds, rejected):
        return {"runs": [{"speed": {"mean": v}, "path": {"mean": 1.0}, "free_rejected": {"mean": r, "n": 3}}
                         for v, r in zip(speeds, rejected)]}

    models = {"gfnn_cubic_3x3": runs((30, 31), (1700, 1800)), "mann8": runs((60, 70), (0, 0)),
              "gfnn_cubic_3x3_smooth": runs((29, 30), (100, 200)),
              "gfnn_cubic_3x3_smooth1e4": runs((40, 41), (2000, 1900))}
    c = judge(extra_claims(models))
    assert c["free_rejected_ratio_smooth_over_cubic"]["verdict"] == "reproduced"
    assert c["free_rejected_ratio_smooth1e4_over_cubic"]["verdict"] == "not reproduced"   # judged on its own
    assert c["speed_mean_ratio_smooth1e4_over_mann8"]["verdict"] == "reproduced"
    assert c["speed_mean_ratio_smooth_over_mann8"]["verdict"] == "reproduced"
    assert c["path_mean_ratio_smooth_over_cubic"]["verdict"] == "not reproduced"   # equal paths: not lower


def test_the_l2_entry_is_judged_on_free_control_against_the_thesis_l2_and_on_the_lap_against_mann8_l2():
    """Amendment 2026-12-14 03:20: GFNN L2 100 against GFNN L2 1 on the rejected frames of the
    free rollouts (runs without free rollouts are left out), and on the lap against MANN 8
    with the same L2."""
    from gfnn.locomotion.claims import extra_claims, judge
    from gfnn.locomotion.experiment import ENTRY_CONFIG, Job

    assert Job("dog", "gfnn_cubic_3x3_l2x100", 0, 10).config().l2 == 100.0
    assert Job("dog", "mann8_l2x100", 0, 10).config().l2 == 100.0 and Job("dog", "mann8", 0, 10).config().l2 == 1.0
    assert set(ENTRY_CONFIG["gfnn_cubic_3x3_l2x100"]) == {"l2"}

    def runs(speeds, rejected):
        return {"runs": [{"speed": {"mean": v}, "path": {"mean": 1.0},
                          "free_rejected": None if r is None else {"mean": r, "n": 3}}
                         for v, r in zip(speeds, rejected)]}

    models = {"gfnn_cubic_3x3": runs((30, 31), (1700, 1800)), "mann8": runs((60, 70), (0, 0)),
              "gfnn_cubic_3x3_l2x100": runs((32, 33, 34), (10, 0, None))}
    c = judge(extra_claims(models))
    fr = c["free_rejected_ratio_l2x100_over_cubic"]
    assert fr["verdict"] == "reproduced" and fr["n_a"] == 2 and fr["ratio"] == pytest.approx(5 / 1750)
    assert "lost_runs" not in fr                                  # the lost-path rule is for speed claims
    assert "speed_mean_ratio_l2x100_over_mann8l2x100" not in c   # its MANN control not trained yet
    assert c["speed_mean_ratio_l2x100_over_cubic"]["verdict"] == "not reproduced"
    models["mann8_l2x100"] = runs((50, 52), (0, 0))
    assert judge(extra_claims(models))["speed_mean_ratio_l2x100_over_mann8l2x100"]["verdict"] == "reproduced"
    models["gfnn_cubic_3x3_l2x100"] = runs((32, 33), (3000, 3100))
    assert judge(extra_claims(models))["free_rejected_ratio_l2x100_over_cubic"]["verdict"] == "not reproduced"


def test_the_pruned_entry_is_compared_with_the_cubic_grid_seed_by_seed():
    """Amendment 2026-12-14 03:45: the pruned grids of seeds 1-5 against the unpruned grids of
    the same seeds (the seed its rule was found on, 0, left out), against MANN 8 on all its seeds."""
    from gfnn.locomotion.claims import extra_claims, judge
    from gfnn.locomotion.experiment import DEFAULT_SEEDS, Job

    assert DEFAULT_SEEDS["gfnn_cubic_3x3_pruned"] == (1, 2, 3, 4, 5)
    j = Job("dog", "gfnn_cubic_3x3_pruned", 2, 300_000)
    assert j.derived == "prune" and j.trained_from() == Job("dog", "gfnn_cubic_3x3", 2, 300_000) and not j.bake

    def runs(seeds, speeds, rejected):
        return {"runs": [{"seed": k, "speed": {"mean": v}, "path": {"mean": 1.0},
                          "free_rejected": {"mean": r, "n": 3}} for k, v, r in zip(seeds, speeds, rejected)]}

    models = {"gfnn_cubic_3x3": runs((0, 1, 2), (10, 50, 52), (1700, 1800, 1900)),
              "gfnn_cubic_3x3_pruned": runs((1, 2), (30, 31), (100, 150)),
              "mann8": runs((0, 1, 2), (60, 70, 65), (0, 0, 0))}
    c = judge(extra_claims(models))
    sp = c["speed_mean_ratio_pruned_over_cubic"]
    assert sp["seeds"] == [[1, 2], [1, 2]] and sp["ratio"] == pytest.approx(30.5 / 51.0)  # cubic seed 0 left out
    assert sp["verdict"] == "reproduced" and sp["paired"]
    fr = c["free_rejected_ratio_pruned_over_cubic"]
    assert fr["ratio"] == pytest.approx(125 / 1850) and fr["verdict"] == "reproduced"
    mp = c["speed_mean_ratio_pruned_over_mann8"]                                   # MANN 8: all its seeds
    assert mp["seeds"] == [[1, 2], [0, 1, 2]] and not mp["paired"] and mp["ratio"] == pytest.approx(30.5 / 65.0)
    # a seed-0 pruned run (the seed the rule was found on) is never judged
    models["gfnn_cubic_3x3_pruned"]["runs"].insert(0, {"seed": 0, "speed": {"mean": 1.0}, "path": {"mean": 1.0},
                                                       "free_rejected": {"mean": 0.0, "n": 3}})
    c0 = judge(extra_claims(models))
    assert c0["speed_mean_ratio_pruned_over_cubic"]["ratio"] == pytest.approx(30.5 / 51.0)
    assert c0["speed_mean_ratio_pruned_over_mann8"]["ratio"] == pytest.approx(30.5 / 65.0)
    del models["gfnn_cubic_3x3_pruned"]["runs"][0]
    # a seed without free rollouts on one side drops out of both sides of the paired claim
    models["gfnn_cubic_3x3_pruned"] = runs((1, 2, 3), (30, 31, 32), (100, 150, 0))
    models["gfnn_cubic_3x3_pruned"]["runs"][2]["free_rejected"] = None
    models["gfnn_cubic_3x3"] = runs((0, 1, 2, 3), (10, 50, 52, 54), (1700, 1800, 1900, 2000))
    f3 = judge(extra_claims(models))["free_rejected_ratio_pruned_over_cubic"]
    assert f3["seeds"] == [[1, 2], [1, 2]] and f3["n_a"] == f3["n_b"] == 2 and f3["ratio"] == pytest.approx(125 / 1850)
    models["gfnn_cubic_3x3_pruned"] = runs((1, 2), (30, 31), (100, 150))
    models["gfnn_cubic_3x3"] = runs((0, 1, 2), (10, 50, 52), (1700, 1800, 1900))
    models["gfnn_cubic_3x3"]["runs"][1]["path_lost_fraction"] = 0.5              # seed 1 of the cubic lost
    assert judge(extra_claims(models))["speed_mean_ratio_pruned_over_cubic"]["verdict"] == "not interpretable (path lost)"
    models["gfnn_cubic_3x3"]["runs"][1]["path_lost_fraction"] = 0.0
    models["gfnn_cubic_3x3"]["runs"][0]["path_lost_fraction"] = 0.5              # seed 0 is not in the pairs
    assert judge(extra_claims(models))["speed_mean_ratio_pruned_over_cubic"]["verdict"] == "reproduced"


def test_training_lock_excludes_a_second_holder(tmp_path):
    """Two processes needing the same run never train it at once (experiment._training_lock)."""
    import fcntl

    from gfnn.locomotion.experiment import _training_lock

    with _training_lock(tmp_path / "run"):
        with open(tmp_path / "run" / ".train.lock") as f:
            with pytest.raises(BlockingIOError):
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    with open(tmp_path / "run" / ".train.lock") as f:      # released afterwards
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)


def test_train_groups_holds_every_members_training_lock(tmp_path, monkeypatch):
    import fcntl

    import gfnn.locomotion.train as train_mod
    from gfnn.locomotion.experiment import train_groups

    seen = []

    def fake_train_seeds(cfg, seeds, out_dir, resume=False):
        for s in seeds:                                        # a single job would block here
            with open(tmp_path / f"synthetic/mann8/seed{s}/.train.lock") as f:
                with pytest.raises(BlockingIOError):
                    fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        seen.append(list(seeds))

    monkeypatch.setattr(train_mod, "train_seeds", fake_train_seeds)
    jobs = plan(datasets=("synthetic",), entries=["mann8"], seeds=(0, 2), steps=2)
    assert train_groups(jobs, tmp_path) == [("synthetic", "mann8", [0, 2])] and seen == [[0, 2]]


def test_two_workers_share_the_evaluations_each_setting_once(tmp_path, monkeypatch):
    """Workers given the settings in other orders (``experiment --settings``) split them: a
    setting being evaluated is locked, the other worker waits, then finds it done."""
    import threading
    import time

    import gfnn.locomotion.experiment as ex

    calls, errors = [], []

    def fake_evaluate(model, out_dir, *a, setting, **k):
        calls.append(setting)
        time.sleep(0.3)
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "eval.json").write_text(json.dumps({"setting": setting}))

    for name, fake in (("_finished", lambda *a: True), ("evaluate_job", fake_evaluate), ("_data_file", lambda *a: None),
                       ("rolling_start_input", lambda f: None), ("data_gamma_support", lambda *a: None)):
        monkeypatch.setattr(ex, name, fake)
    job = Job("synthetic", "gfnn_cubic_3x3", 0, 3)

    def worker(order):
        try:
            assert ex.run_job(job, tmp_path, settings=order) == {"setting": "rolling"}
        except BaseException as e:  # noqa: BLE001 - reported below
            errors.append(e)

    orders = [("rolling", "idle", "limited", "clamped"), ("rolling", "clamped", "limited", "idle")]
    ts = [threading.Thread(target=worker, args=(o,)) for o in orders]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert errors == [] and sorted(calls) == sorted(ex.EVAL_SETTINGS)
    with pytest.raises(ValueError, match="unknown evaluation setting"):
        ex.run_job(job, tmp_path, settings=("rolling", "fast"))


def test_evaluation_runs_on_one_blas_thread_unless_told(monkeypatch):
    """evaluate_job sets OpenBLAS to ``blas_threads`` (default 1) for its duration, then restores it."""
    import gfnn.locomotion.experiment as ex
    from gfnn.runtime import get_blas_threads, set_blas_threads

    before = get_blas_threads()
    if before is None:
        pytest.skip("numpy without an OpenBLAS to set")
    seen = []
    monkeypatch.setattr(ex, "_evaluate_job", lambda *a: seen.append(get_blas_threads()) or {})
    try:
        set_blas_threads(2)
        ex.evaluate_job("model.json", "out")
        assert get_blas_threads() == 2                                 # restored afterwards
        ex.evaluate_job("model.json", "out", blas_threads=None)
    finally:
        set_blas_threads(before)
    assert seen == [1, 2]


def _hold(path):
    """Hold ``path``'s flock from another open file (as another process would)."""
    import fcntl

    path.parent.mkdir(parents=True, exist_ok=True)
    f = open(path, "a")
    fcntl.flock(f, fcntl.LOCK_EX)
    return f


def test_not_waiting_retries_a_lock_held_for_a_moment(tmp_path, monkeypatch):
    """A worker that does not wait still retries for a moment (a status probe holds a lock for
    microseconds): a lock released within the retries is taken, with one try it is Busy."""
    import threading

    import gfnn.locomotion.experiment as ex

    def hold_for(seconds):
        f = _hold(tmp_path / "run" / ".train.lock")
        threading.Timer(seconds, f.close).start()

    monkeypatch.setattr(ex, "_BUSY_TRIES", 1)
    held = _hold(tmp_path / "run" / ".train.lock")   # released by hand: no race with a timer
    with pytest.raises(ex.Busy):
        with ex._folder_lock(tmp_path / "run", ".train.lock", wait=False):
            pass
    held.close()
    monkeypatch.setattr(ex, "_BUSY_TRIES", 60)            # 3 s of retries
    hold_for(0.1)
    with ex._folder_lock(tmp_path / "run", ".train.lock", wait=False):
        assert ex._locked(tmp_path / "run", ".train.lock")


def test_not_waiting_for_a_held_lock_raises_busy_and_a_free_one_is_taken(tmp_path):
    from gfnn.locomotion.experiment import Busy, _folder_lock, _locked

    assert not _locked(tmp_path / "run", ".train.lock") and not (tmp_path / "run").exists()  # a probe creates nothing
    f = _hold(tmp_path / "run" / ".train.lock")
    try:
        assert _locked(tmp_path / "run", ".train.lock")
        with pytest.raises(Busy, match="another process holds .train.lock"):
            with _folder_lock(tmp_path / "run", ".train.lock", wait=False):
                pass
    finally:
        f.close()
    assert not _locked(tmp_path / "run", ".train.lock")
    with _folder_lock(tmp_path / "run", ".train.lock", wait=False):
        assert _locked(tmp_path / "run", ".train.lock")


def _fake_evaluations(monkeypatch) -> list:
    """Evaluations that only write an empty ``eval.json``; returns the settings evaluated, in order."""
    import gfnn.locomotion.experiment as ex

    seen = []
    monkeypatch.setattr(ex, "evaluate_job", lambda model, out_dir, *a, setting, **k: (
        seen.append(setting), out_dir.mkdir(parents=True, exist_ok=True), (out_dir / "eval.json").write_text("{}")))
    for name, fake in (("_data_file", lambda *a: None), ("rolling_start_input", lambda f: None),
                       ("data_gamma_support", lambda *a: None)):
        monkeypatch.setattr(ex, name, fake)
    return seen


def _fake_run(folder, steps=3, settings=("eval",)):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "model.json").write_text("{}")
    (folder / "run.json").write_text(json.dumps({"steps": steps}))
    for s in settings:
        (folder / s).mkdir(exist_ok=True)
        (folder / s / "eval.json").write_text("{}")


def test_job_status_reads_every_state_without_touching_the_job(tmp_path):
    from gfnn.locomotion.experiment import EVAL_SETTINGS, job_status, settings_needed

    every = [st.folder for st in EVAL_SETTINGS.values()]
    cubic, mann, lin = (Job("dog", e, 1, 3) for e in ("gfnn_cubic_3x3", "mann8", "gfnn_linear_5"))
    assert "clamped" in settings_needed(cubic) and "clamped" not in settings_needed(mann)
    assert job_status(cubic, tmp_path) == ("to do", "train gfnn_cubic_3x3 seed 1 from step 0, then evaluate")
    rec = {"steps": 3, "settings": {s: {} for s in EVAL_SETTINGS}}
    ledger = {"dog/gfnn_cubic_3x3/seed1": rec, "dog/gfnn_linear_5/seed1": rec,
              "dog/mann8/seed1": {"steps": 3, "settings": {s: {} for s in settings_needed(mann)}}}
    assert job_status(cubic, tmp_path, ledger)[0] == "recorded"
    assert job_status(mann, tmp_path, ledger)[0] == "recorded"          # MANN has no clamped setting
    assert job_status(lin, tmp_path, ledger)[0] == "recorded"
    assert job_status(Job("dog", "gfnn_cubic_3x3", 1, 9), tmp_path, ledger)[0] == "lost"  # another schedule
    del ledger["dog/gfnn_linear_5/seed1"]
    state, detail = job_status(lin, tmp_path, ledger)                  # its source is recorded, not here
    assert state == "lost" and "its source gfnn_cubic_3x3 seed 1" in detail
    src = cubic.folder(tmp_path)
    (src / "checkpoints").mkdir(parents=True)
    (src / "checkpoints" / "latest.json").write_text(json.dumps({"step": 2500}))
    assert job_status(cubic, tmp_path, ledger) == ("to do", "train gfnn_cubic_3x3 seed 1 from step 2,500, then evaluate")
    f = _hold(src / ".train.lock")
    try:
        assert job_status(lin, tmp_path, ledger) == ("busy", "gfnn_cubic_3x3 seed 1 is training in another process")
    finally:
        f.close()
    _fake_run(src, settings=every[:2])
    assert job_status(lin, tmp_path, ledger) == ("to do", "make it from its source, then evaluate " + ", ".join(EVAL_SETTINGS))
    f = _hold(lin.folder(tmp_path) / ".train.lock")
    try:
        assert job_status(lin, tmp_path, ledger) == ("busy", "gfnn_linear_5 seed 1 is being made from its source in another process")
    finally:
        f.close()
    assert job_status(cubic, tmp_path, ledger) == ("to do", "evaluate " + ", ".join(list(EVAL_SETTINGS)[2:]))
    _fake_run(src, settings=every)
    assert job_status(cubic, tmp_path, ledger) == ("done", "evaluated here")
    assert [f.name for f in lin.folder(tmp_path).iterdir()] == [".train.lock"]   # only the test's own lock
    assert job_status(Job("dog", "gfnn_cubic_3x3", 1, 9), tmp_path, ledger)[1].startswith(
        "train gfnn_cubic_3x3 seed 1 from step 2,500")       # evaluated, but at another schedule: not done
    _fake_run(lin.folder(tmp_path), steps=2, settings=every)    # made from the source at 2 steps: stale
    assert job_status(lin, tmp_path, ledger) == ("to do", "make it again from its source (its record is stale)")
    import shutil

    shutil.rmtree(lin.folder(tmp_path))
    _fake_run(lin.folder(tmp_path), steps=3, settings=every[:1])
    assert job_status(lin, tmp_path, ledger) == ("to do", "evaluate " + ", ".join(list(EVAL_SETTINGS)[1:]))
    shutil.rmtree(src)                                        # a made derived job needs no source to evaluate
    assert job_status(lin, tmp_path, ledger)[0] == "to do"
    _fake_run(lin.folder(tmp_path), steps=3, settings=every)
    assert job_status(lin, tmp_path, ledger) == ("done", "evaluated here")


def test_a_made_derived_job_is_evaluated_without_its_source(tmp_path, monkeypatch):
    """A bake made from its source at the job's schedule is evaluated even when the source's
    folder is gone (another machine): the source is not trained again."""
    import gfnn.locomotion.experiment as ex
    import gfnn.locomotion.train as train_mod

    def no_training(*a, **k):
        raise AssertionError("the source was trained again")

    monkeypatch.setattr(train_mod, "train_locomotion", no_training)
    monkeypatch.setattr(train_mod, "bake_model_file", no_training)
    seen = _fake_evaluations(monkeypatch)
    job = Job("dog", "gfnn_linear_5", 1, 3)
    _fake_run(job.folder(tmp_path), steps=3, settings=("eval",))
    ex.run_job(job, tmp_path)
    assert seen == list(ex.EVAL_SETTINGS)[1:]
    _fake_run(job.folder(tmp_path), steps=2, settings=())      # stale (another schedule): needs its source
    with pytest.raises(AssertionError, match="trained again"):
        ex.run_job(job, tmp_path)


def test_a_worker_that_does_not_wait_skips_busy_trainings_and_settings(tmp_path, monkeypatch):
    import gfnn.locomotion.experiment as ex

    calls = _fake_evaluations(monkeypatch)
    job = Job("synthetic", "mann8", 0, 3)
    out = job.folder(tmp_path)
    held = [_hold(out / ".train.lock"), _hold(tmp_path / "synthetic/gfnn_cubic_3x3/seed0/.train.lock")]
    try:                                                   # not trained, training held elsewhere
        with pytest.raises(ex.Busy):
            ex.run_job(job, tmp_path, wait=False)
        with pytest.raises(ex.Busy):                       # a bake whose source is busy too
            ex.run_job(Job("synthetic", "gfnn_linear_3", 0, 3), tmp_path, wait=False)
    finally:
        for f in held:
            f.close()
    assert calls == [] and not (tmp_path / "synthetic/gfnn_linear_3/seed0/model.json").exists()
    _fake_run(out, settings=())
    g = _hold(out / "eval" / ".eval.lock")                  # another worker evaluates `rolling`
    try:
        assert ex.run_job(job, tmp_path, wait=False) == {}
    finally:
        g.close()
    assert calls == [s for s in ex.settings_needed(job) if s != "rolling"]
    assert ex.run_job(job, tmp_path, wait=False) == {} and calls[-1] == "rolling"


def test_experiment_dry_run_prints_states_and_skip_recorded_drops_the_ledgers_runs(tmp_path):
    from typer.testing import CliRunner

    from gfnn.locomotion.cli import app
    from gfnn.locomotion.ledger import save_ledger

    rec = {"dataset": "dog", "entry": "mann8", "seed": 0, "steps": 3,
           "settings": {s: {"path": {"mean": 1.0}, "speed": {"mean": 2.0}} for s in ("rolling", "idle", "limited")}}
    ledger = save_ledger(tmp_path / "runs.json", {"dog/mann8/seed0": rec,
                                                  "dog/mann8/seed1": {**rec, "seed": 1}})
    _fake_run(tmp_path / "root/dog/mann8/seed1", steps=3, settings=("eval",))   # here, partly evaluated
    base = ["experiment", "--root", str(tmp_path / "root"), "--datasets", "dog", "--entries", "mann8",
            "--seeds", "0,1,2", "--steps", "3", "--ledger", str(ledger)]
    r = CliRunner(env={"COLUMNS": "200"}).invoke(app, [*base, "--dry-run"])
    assert r.exit_code == 0, r.output
    lines = r.output.splitlines()
    assert len(lines) == 3 and "[recorded: in the run ledger]" in lines[0]
    assert "[to do: evaluate idle, limited]" in lines[1] and "[to do: train mann8 seed 2 from step 0" in lines[2]
    r = CliRunner(env={"COLUMNS": "200"}).invoke(app, [*base, "--dry-run", "--skip-recorded"])
    assert r.exit_code == 0 and [ln.split()[3] for ln in r.output.splitlines()] == ["1", "2"]
    r = CliRunner(env={"COLUMNS": "200"}).invoke(app, [*base[:-1], str(tmp_path / "none.json"), "--skip-recorded", "--dry-run"])
    assert r.exit_code == 2 and "no such file" in " ".join(r.output.replace("│", " ").split())
    f = _hold(tmp_path / "root/dog/mann8/seed2/.train.lock")   # another worker trains seed 2
    try:
        r = CliRunner(env={"COLUMNS": "200"}).invoke(app, [*base, "--skip-recorded", "--skip-busy", "--seeds", "2"])
    finally:
        f.close()
    assert r.exit_code == 0 and "skipped:" in r.output and "another process holds .train.lock" in r.output
    (tmp_path / "bad.json").write_text("{")
    r = CliRunner(env={"COLUMNS": "200"}).invoke(app, [*base[:-1], str(tmp_path / "bad.json"), "--dry-run"])
    assert r.exit_code == 2 and "not JSON" in " ".join(r.output.replace("│", " ").split())


def test_extending_a_trained_run_retires_its_old_evaluations(tmp_path, monkeypatch):
    """A run trained further (a longer schedule) is another model: the evaluations of the
    shorter one are kept beside as ``<folder>.stale-<steps>`` and the run is evaluated again."""
    import gfnn.locomotion.experiment as ex
    import gfnn.locomotion.train as train_mod

    job = Job("dog", "mann8", 0, 3)
    out = job.folder(tmp_path)
    _fake_run(out, steps=2, settings=("eval", "eval_idle"))
    (out / "eval.stale-2").mkdir()                         # retired once already at this schedule
    monkeypatch.setattr(train_mod, "train_locomotion", lambda cfg, o, resume: (o / "run.json").write_text(
        json.dumps({"steps": cfg.steps})))
    ex.run_job(job, tmp_path, evaluate=False)
    assert sorted(d.name for d in out.iterdir() if d.is_dir()) == ["eval.stale-2", "eval.stale-2-1",
                                                                    "eval_idle.stale-2"]
    assert (out / "eval.stale-2-1" / "eval.json").is_file()
    ex.run_job(job, tmp_path, evaluate=False)              # finished: nothing retired again
    assert (out / "eval.stale-2-1").is_dir() and not (out / "eval.stale-3").exists()


def test_extending_seeds_together_retires_their_old_evaluations_first(tmp_path, monkeypatch):
    import gfnn.locomotion.train as train_mod
    from gfnn.locomotion.experiment import train_groups

    _fake_run(tmp_path / "synthetic/mann8/seed0", steps=2, settings=("eval",))
    seen = []

    def fake_train_seeds(cfg, seeds, out_dir, resume=False):   # retired before the training starts
        seen.append(sorted(d.name for d in (tmp_path / "synthetic/mann8/seed0").iterdir() if d.is_dir()))

    monkeypatch.setattr(train_mod, "train_seeds", fake_train_seeds)
    train_groups(plan(datasets=("synthetic",), entries=["mann8"], seeds=(0, 1), steps=3), tmp_path)
    assert seen == [["eval.stale-2"]]
