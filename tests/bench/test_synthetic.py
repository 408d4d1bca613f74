"""Synthetic benchmark (thesis §3.3): problems, sampling, stacked trainer, API, CLI smoke."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from gfnn.bench import synth_problems as sp
from gfnn.bench import synthetic as syn
from gfnn.bench.synth_stack import BatchStream, Normaliser, Replica, build_model, model_inputs, train_stack
from gfnn.nn.models import MLP, count_parameters


# ---------------------------------------------------------------- functions and sampling
def test_functions_known_values():
    assert sp.rosenbrock(1.0, 1.0) == 0.0  # standard minimum, not the printed (1 - x^2)
    assert sp.rosenbrock(0.0, 0.0) == 1.0
    assert abs(sp.ackley(0.0, 0.0)) < 1e-12
    assert sp.ackley(1.0, 0.0) == pytest.approx(20 - 20 * math.exp(-0.2 * math.sqrt(0.5)), rel=1e-12)


@settings(max_examples=50, deadline=None)
@given(st.floats(-30, 30), st.floats(-30, 30))
def test_ackley_is_the_standard_form(x, y):
    std = (-20 * math.exp(-0.2 * math.sqrt(0.5 * (x * x + y * y)))
           - math.exp(0.5 * (math.cos(2 * math.pi * x) + math.cos(2 * math.pi * y))) + math.e + 20)
    assert sp.ackley(x, y) == pytest.approx(std, rel=1e-10, abs=1e-10)


def test_stratified_sampling_fills_every_cell():
    rng = np.random.default_rng(0)
    region = ((-5.0, 5.0), (-2.0, 4.0))
    pts = sp.sample_stratified(region, (10, 6), 7, rng)
    assert pts.shape == (10 * 6 * 7, 2)
    cx = np.floor((pts[:, 0] + 5.0) / 1.0).astype(int)
    cy = np.floor((pts[:, 1] + 2.0) / 1.0).astype(int)
    counts = np.zeros((10, 6), int)
    np.add.at(counts, (cx, cy), 1)
    assert (counts == 7).all()


def test_revised_dataset_split_per_cell():
    d = sp.make_dataset(sp.PROBLEMS["ackley_revised"], 0)
    assert d["x_train"].shape == (1200, 2) and d["x_test"].shape == (300, 2)
    for x, per in ((d["x_train"], 12), (d["x_test"], 3)):
        cell = np.floor(x + 5.0).astype(int)
        counts = np.zeros((10, 10), int)
        np.add.at(counts, (cell[:, 0], cell[:, 1]), 1)
        assert (counts == per).all()
    assert np.allclose(d["y_test"], sp.ackley(d["x_test"][:, 0], d["x_test"][:, 1]))


def test_uniform_dataset_in_region_and_split():
    p = sp.PROBLEMS["rosenbrock"]
    d = sp.make_dataset(p, 3)
    assert d["x_train"].shape == (160, 2) and d["x_test"].shape == (40, 2)
    allx = np.concatenate([d["x_train"], d["x_test"]])
    assert allx[:, 0].min() >= -2 and allx[:, 0].max() <= 2
    assert allx[:, 1].min() >= -1 and allx[:, 1].max() <= 3
    assert not np.allclose(sp.make_dataset(p, 4)["x_train"], d["x_train"])


def test_stored_dataset_roundtrip_and_mismatch(tmp_path):
    p = sp.PROBLEMS["ackley_small"]
    a = sp.stored_dataset(p, 1, tmp_path)
    b = sp.stored_dataset(p, 1, tmp_path)  # now read back
    for k in a:
        assert np.array_equal(a[k], b[k])
    bad = dict(a, y_test=a["y_test"] + 1.0)
    sp.save_dataset(sp.dataset_path(tmp_path, p.name, 1), bad)
    with pytest.raises(ValueError, match="does not match"):
        sp.stored_dataset(p, 1, tmp_path)


def test_committed_datasets_match_their_functions():
    root = syn.repo_root()
    if root is None or not (root / "benchmarks" / "data" / "synthetic").is_dir():
        pytest.skip("no checkout with benchmarks/data/synthetic")
    for name, prob in sp.PROBLEMS.items():
        path = sp.dataset_path(root / "benchmarks" / "data" / "synthetic", name, 0)
        if path.exists():
            sp.stored_dataset(prob, 0, path.parent)  # raises on a mismatch


# ---------------------------------------------------------------- normalisation, batches
def test_normaliser_and_gamma_maps():
    rng = np.random.default_rng(0)
    x = sp.sample_uniform(((-3, 1), (10, 20)), 500, rng)
    y = x[:, 0] * 2 + 5
    n = Normaliser.fit(x, y)
    assert np.allclose(n.x(x).mean(0), 0, atol=1e-12) and np.allclose(n.x(x).std(0), 1)
    assert np.allclose(n.y_inverse(n.y(y)), y)
    g = n.gamma(x, "sigmoid")
    assert 0 < g.min() and g.max() < 1 and 0.1 < g.min() < 0.25  # uniform data: ~[0.15, 0.85]
    m = n.gamma(x, "minmax")
    assert m.min(0) == pytest.approx([0, 0]) and m.max(0) == pytest.approx([1, 1])
    with pytest.raises(ValueError, match="gamma mapping"):
        n.gamma(x, "tanh")


def test_batch_stream_is_a_permutation_stream():
    s = BatchStream(10, 4, seed=3)
    idx = s.take(5).reshape(-1)  # 20 indices = two epochs
    assert sorted(idx[:10]) == list(range(10)) and sorted(idx[10:]) == list(range(10))
    s2 = BatchStream(10, 4, seed=3)
    assert np.array_equal(np.concatenate([s2.take(2), s2.take(3)]).reshape(-1), idx)


# ---------------------------------------------------------------- stacked == single runs
def _single_run(rep: Replica, grid, hidden, steps, dtype):
    m = build_model(grid, hidden, rep.init_seed, dtype)
    opt = torch.optim.Adam(m.parameters(), lr=1e-3)
    xn, g = model_inputs(m, rep.x_train, rep.norm, rep.gamma_map, dtype)
    yn = torch.as_tensor(rep.norm.y(rep.y_train), dtype=dtype)[:, None]
    for i in BatchStream(rep.x_train.shape[0], 32, rep.batch_seed).take(steps):
        i = torch.from_numpy(i)
        p = m(xn[i]) if isinstance(m, MLP) else m(xn[i], g[i])
        loss = ((p - yn[i]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    return m


@pytest.mark.parametrize("grid,hidden", [((3, 3), (8, 8)), ((1, 1), (12, 12)), ((5, 2), (6, 5))])
def test_stacked_replica_equals_single_run(grid, hidden):
    d0 = sp.make_dataset(sp.PROBLEMS["rosenbrock"], 0)
    d1 = sp.make_dataset(sp.PROBLEMS["ackley"], 1)
    reps = [Replica(d0["x_train"], d0["y_train"], "sigmoid", 0, 0),
            Replica(d1["x_train"], d1["y_train"], "minmax", 5, 9),
            Replica(d0["x_train"], d0["y_train"], "minmax", 2, 2)]
    models, info = train_stack(reps, grid, hidden, steps=37, chunk=10, dtype=torch.float64)
    assert info["replicas"] == 3 and len(info["final_train_mse"]) == 3
    for k in (0, 1):
        ref = _single_run(reps[k], grid, hidden, 37, torch.float64)
        for a, b in zip(ref.parameters(), models[k].parameters()):
            assert torch.allclose(a, b, rtol=0, atol=1e-12)
    # replicas really are different runs
    assert not torch.allclose(models[0].layers[0].weight, models[2].layers[0].weight)


def test_stack_rejects_mixed_training_sizes():
    d = sp.make_dataset(sp.PROBLEMS["rosenbrock"], 0)
    r = sp.make_dataset(sp.PROBLEMS["ackley_revised"], 0)
    with pytest.raises(ValueError, match="same size"):
        train_stack([Replica(d["x_train"], d["y_train"]), Replica(r["x_train"], r["y_train"])], (2, 2), (4, 4), 1)


# ---------------------------------------------------------------- models, baselines, API
def test_benchmark_models_have_the_thesis_parameter_counts():
    for grid, hidden in syn.MODELS_T31:
        assert count_parameters(build_model(grid, hidden, 0)) == syn.THESIS_T31_PARAMS[grid[0]]
    for grid, hidden in syn.MODELS_T33:
        assert count_parameters(build_model(grid, hidden, 0)) == syn.THESIS_T33[grid[0]][0]


def test_interp_baseline_exact_on_a_plane():
    p = sp.Problem("plane", lambda x, y: 3 * x - 2 * y + 1, ((0, 1), (0, 1)))
    d = sp.make_dataset(p, 0)
    out = syn.interp_baselines(p, d)
    from scipy.spatial import Delaunay

    inside = Delaunay(d["x_train"]).find_simplex(d["x_test"]) >= 0
    err = np.asarray(out["linear_interp_data"]["test_abs_errors"])
    assert inside.sum() >= 30 and err[inside].max() < 1e-9  # inside the hull: exact
    assert (~inside).any() and (err[~inside] > 0).all()  # outside the hull (there are such points): nearest value
    assert out["linear_interp_grid15"]["test"]["mean"] < 0.5


def test_run_problem_learns_a_smooth_function():
    res = syn.run_problem(lambda x, y: x + 2 * y, ((-1, 1), (0, 2)), (2, 2), (8, 8), n_samples=100,
                          steps=400, seed=0, lr=5e-3, dense_n=30)
    for k in ("median", "mean", "sd", "params", "dense", "ci95_mean", "baked", "seconds"):
        assert k in res
    assert res["params"] == count_parameters(res["model"])
    assert res["steps"] == 400
    assert res["ci95_mean"][0] <= res["mean"] <= res["ci95_mean"][1]
    assert min(res["test_abs_errors"]) <= res["median"] <= max(res["test_abs_errors"])
    assert res["mean"] < 0.15  # the range of x + 2y is 6; an untrained model errs by ~1.5
    assert set(res["baked"]) == {"linear", "constant"} and res["baked"]["linear"]["grid"] == [4, 4]
    assert res["baked"]["linear"]["test"]["mean"] < 0.5


def test_run_problem_validates():
    with pytest.raises(ValueError, match="region"):
        syn.run_problem(sp.ackley, ((1, 0), (0, 1)), (2, 2), (4, 4), steps=1)
    with pytest.raises(ValueError, match="batch"):
        syn.run_problem(sp.ackley, ((0, 1), (0, 1)), (2, 2), (4, 4), n_samples=20, steps=1)


def test_job_and_aggregate_keys(tmp_path):
    job = syn.Job("t", ("ackley_small",), (2, 2), (4, 4), (0, 1), 20, {"sigmoid": (0, 1), "minmax": (0,)})
    rec = syn.run_job(job, tmp_path / "data", tmp_path / "pred")
    syn.write_json_atomic(tmp_path / "jobs" / "t.json", rec)
    extra = syn.Job("t_minmax", ("ackley_small",), (2, 2), (4, 4), (1,), 20, {"minmax": (1,)})
    syn.write_json_atomic(tmp_path / "jobs" / "t_minmax.json", syn.run_job(extra, tmp_path / "data"))
    missing = syn.Job("u", ("ackley_small",), (3, 3), (4, 4), (0,), 20, {"sigmoid": (0,)})
    out = syn.aggregate(tmp_path / "jobs", tmp_path / "data", [job, extra, missing], {"command": "x"})
    json.dumps(out)
    assert out["missing_jobs"] == ["u"]
    (m,) = out["problems"]["ackley_small"]["models"]
    for k in ("grid", "hidden", "params", "steps", "seeds", "median", "mean", "sd"):
        assert k in m
    assert m["grid"] == [2, 2] and m["seeds"] == [0, 1] and m["steps"] == 20
    assert m["mean"] == pytest.approx(np.mean([s["mean"] for s in m["per_seed"]]))
    (mm,) = out["problems"]["ackley_small"]["variants"]["gamma_minmax"]["models"]
    assert mm["seeds"] == [0, 1]  # merged across the two job files
    assert set(mm["stack_replicas"]) == {"t", "t_minmax"}
    assert (tmp_path / "pred" / "ackley_small__sigmoid__2x2__seed0.npy").exists()


def test_cli_smoke(tmp_path):
    from typer.testing import CliRunner

    from gfnn.bench.cli import app

    r = CliRunner(env={"COLUMNS": "200"}).invoke(app, ["synthetic", "--problem", "ackley_small", "--steps", "5", "--seeds", "0",
                                 "--minmax-seeds", "none", "--grids", "1,2", "--out", str(tmp_path), "--data", str(tmp_path / "d")])
    assert r.exit_code == 0, r.output
    out = json.loads((tmp_path / "synthetic.json").read_text())
    assert [m["grid"] for m in out["problems"]["ackley_small"]["models"]] == [[1, 1], [2, 2]]
    assert out["problems"]["ackley_small"]["models"][1]["steps"] == 5
    assert "mean |error| on the held-out test sample" in r.output
    cmd = out["meta"]["command"] if "meta" in out else out["command"]
    assert "--grids 1,2" in cmd and "--minmax-seeds none" in cmd and f"--data {tmp_path / 'd'}" in cmd
    # the same folder with other settings trains again (it had kept the 5-step records)
    r = CliRunner(env={"COLUMNS": "200"}).invoke(app, ["synthetic", "--problem", "ackley_small", "--steps", "7", "--seeds",
                                 "0", "--minmax-seeds", "none", "--grids", "1,2", "--out", str(tmp_path), "--data",
                                 str(tmp_path / "d")])
    assert r.exit_code == 0 and "other settings" in r.output, r.output
    out = json.loads((tmp_path / "synthetic.json").read_text())
    assert [m["steps"] for m in out["problems"]["ackley_small"]["models"]] == [7, 7]
    bad = CliRunner(env={"COLUMNS": "200"}).invoke(app, ["synthetic", "--problem", "nope", "--out", str(tmp_path)])
    assert bad.exit_code != 0
    bad = CliRunner(env={"COLUMNS": "200"}).invoke(app, ["synthetic", "--grids", "x", "--out", str(tmp_path)])
    assert bad.exit_code == 2 and "grid sides must be integers" in bad.output
