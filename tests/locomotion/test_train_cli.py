"""Smoke training through the CLI, model files on the numpy runtime, parameter counts."""

from __future__ import annotations

import importlib.util
import json
import re

import numpy as np
import pytest
from typer.testing import CliRunner

from gfnn.locomotion.cli import app
from gfnn.locomotion.train import (MODEL_KINDS, THESIS_PARAMS, LocomotionTrainConfig, build_model,
                                   mann_gating_features)

runner = CliRunner(env={"COLUMNS": "200"})  # errors unwrapped, whatever the terminal


def test_thesis_parameter_counts_and_the_17_gating_features():
    for kind in ("gfnn", "mann8", "mann9"):
        m = build_model(LocomotionTrainConfig(model=kind))
        assert sum(p.numel() for p in m.parameters()) == THESIS_PARAMS[kind], kind
    g = mann_gating_features()
    assert len(g) == 17 == len(set(g))
    assert set(MODEL_KINDS) == {"gfnn", "mann8", "mann9", "mlp"}


def _train(tmp_path, model, steps, *extra):
    out = tmp_path / model
    args = ["train", "--model", model, "--data", "synthetic", "--steps", str(steps), "--out", str(out),
            "--minutes", "0.4", "--test-minutes", "0.2", "--hidden", "8,8", "--kde-n", "500",
            "--val-every", "4", "--checkpoint-every", "4", "--no-progress", *extra]
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output + repr(r.exception)
    assert r.stderr.startswith("preparing the synthetic data (")   # said before the silent seconds of it
    return out, json.loads(r.stdout)


@pytest.mark.parametrize("model", ["gfnn", "mann8"])
def test_smoke_train_through_the_cli_saves_a_runnable_model(tmp_path, model):
    out, summary = _train(tmp_path, model, 6)
    assert summary["steps"] == 6 and np.isfinite(summary["loss"])
    run = json.loads((out / "run.json").read_text())
    assert run["config"]["model"] == model and run["config"]["lr"] == 1e-4
    assert (run["restructure"] is not None) == (model == "gfnn")     # thesis default
    from gfnn.runtime import load_runtime

    rt = load_runtime(out / "model.json")
    h = rt.header
    assert h["layout"]["input"]["size"] == 210 and h["layout"]["output"]["size"] == 351
    assert (h["gamma"] or {}).get("name") == ("locomotion" if model == "gfnn" else None)
    x = np.asarray(h["meta"]["locomotion"]["initial_input"], np.float32)
    assert rt.predict(x).shape == (351,)
    # resume continues from the checkpoint to a longer schedule; a row the killed run had logged
    # past the checkpoint (here step 12) is dropped as the CSV's rows are
    with open(out / "expert_norms.jsonl", "a") as f:
        f.write('{"step": 12, "layers": [[1.0]]}\n')
    _, s2 = _train(tmp_path, model, 8, "--resume")
    assert s2["steps"] == 8
    # every checkpoint logged every expert's weight norm per layer, the resumed ones too
    from gfnn.io import load_model
    from gfnn.locomotion.experts import expert_norms, read_expert_norms

    rows = read_expert_norms(out)
    assert [r["step"] for r in rows] == [4, 6, 8]
    final = expert_norms(load_model(out / "model.json").model)
    n_experts = 9 if model == "gfnn" else 8
    assert [len(layer) for layer in rows[-1]["layers"]] == [n_experts] * 3
    np.testing.assert_allclose(np.concatenate(rows[-1]["layers"]), np.concatenate(final), rtol=1e-5)
    assert not np.allclose(np.concatenate(rows[0]["layers"]), np.concatenate(final))   # it trained
    with open(out / "expert_norms.jsonl", "a") as f:
        f.write('{"step": 9, "layers": [[1.0')                 # a torn line from a killed process
    assert [r["step"] for r in read_expert_norms(out)] == [4, 6, 8]
    _train(tmp_path, model, 4, "--force")                     # a fresh start: the earlier log goes
    assert [r["step"] for r in read_expert_norms(out)] == [4]
    assert h["meta"]["locomotion"]["turn_envelope"]["max_turn_rad_s"]
    assert h["meta"]["locomotion"]["acceleration_limit_cm_s2"] > 0
    sup = h["meta"]["locomotion"]["gamma_support"]
    assert (sup is not None) == (model == "gfnn")
    if sup:
        assert len(sup["lo"]) == len(sup["hi"]) == 10 and all(a <= b for a, b in zip(sup["lo"], sup["hi"]))
    from gfnn.runtime import get_blas_threads, set_blas_threads

    before = get_blas_threads()
    r = runner.invoke(app, ["rollout", str(out / "model.json"), "--seconds", "1", "--bvh",
                            str(tmp_path / "r.bvh"), "--json", "--limit-turn", "--limit-accel",
                            "--blas-threads", "2"])
    assert r.exit_code == 0, r.output
    rep = json.loads(r.output)
    assert rep["frames"] == 24 and (tmp_path / "r.bvh").is_file()
    if before is not None:                   # numpy on OpenBLAS: the option reaches it
        try:
            assert get_blas_threads() == 2
            r = runner.invoke(app, ["rollout", str(out / "model.json"), "--seconds", "1", "--json"])
            assert r.exit_code == 0 and get_blas_threads() == 1, r.output    # the default: one thread
        finally:
            set_blas_threads(before)
    r = runner.invoke(app, ["rollout", str(out / "model.json"), "--seconds", "1", "--json", "--speed", "40",
                            "--start-assist", "150"])
    assert r.exit_code == 0 and json.loads(r.output)["start_assists"] >= 1, r.output   # from the start pose
    r = runner.invoke(app, ["rollout", str(out / "model.json"), "--seconds", "1", "--start-assist", "5"])
    flat = " ".join(r.output.replace("│", " ").split())
    assert r.exit_code == 2 and "start-assist" in flat and "still speed" in flat
    r = runner.invoke(app, ["rollout", str(out / "model.json"), "--seconds", "1", "--json", "--clamp-gamma"])
    if model == "gfnn":   # the support is in the model file
        assert r.exit_code == 0, r.output
    else:                 # MANN has no grid coordinate: a clear CLI error
        assert r.exit_code != 0 and "clamp_gamma needs a GFNN" in r.output


def test_bake_cli_gives_a_linear_model(tmp_path):
    out, _ = _train(tmp_path, "gfnn", 2)
    r = runner.invoke(app, ["bake", str(out / "model.json"), "--sizes", "5", "--out", str(tmp_path / "lin5")])
    assert r.exit_code == 0, r.output
    from gfnn.runtime import load_runtime

    cub, lin = load_runtime(out / "model.json"), load_runtime(tmp_path / "lin5.json")
    assert lin.mode == "linear" and lin.grid_sizes == (5, 5)
    x = np.asarray(cub.header["meta"]["locomotion"]["initial_input"], np.float32)
    assert np.isfinite(lin.predict(x)).all()
    # at the baked grid's knots the linear model is the cubic one (eq. 3.9-3.10), off them it is not
    knots = [np.arange(n) / (n if p else n - 1) for n, p in zip(lin.grid_sizes, lin.periodic)]
    g = np.stack(np.meshgrid(*knots, indexing="ij"), -1).reshape(-1, 2).astype(np.float32)
    xs = np.repeat(x[None], len(g), 0)
    np.testing.assert_allclose(lin.predict(xs, g), cub.predict(xs, g), rtol=1e-4, atol=1e-3)
    off = g[:1] + np.float32(0.5) * np.array([[knots[0][1], knots[1][1]]], np.float32)   # a cell's centre
    assert not np.allclose(lin.predict(xs[:1], off), cub.predict(xs[:1], off), rtol=1e-4, atol=1e-3)


def test_prune_cli_replaces_the_unsupported_experts_and_refuses_bad_input(tmp_path):
    out, _ = _train(tmp_path, "gfnn", 2)
    r = runner.invoke(app, ["prune", str(out), "--threshold", "0.05", "--out", str(tmp_path / "pruned")])
    assert r.exit_code == 0, r.output
    rep = json.loads(r.output)
    from gfnn.io.modelfile import read_model_file
    from gfnn.runtime import load_runtime

    (_, a), (h, b) = read_model_file(out / "model.json"), read_model_file(tmp_path / "pruned.json")
    replaced = {int(e): v for e, v in rep["replaced"].items()}
    assert replaced and all(v // 3 == 1 for v in replaced.values())     # from the centre direction column
    mass = np.array(h["meta"]["pruned_from"]["mean_weight"])
    assert set(replaced) == set(np.flatnonzero(mass < 0.05))
    for k in ("model.layers.0.weight", "model.layers.2.bias"):
        for e in range(9):
            assert np.array_equal(b[k][e], a[k][replaced.get(e, e)])
    x = np.asarray(h["meta"]["locomotion"]["initial_input"], np.float32)
    assert np.isfinite(load_runtime(tmp_path / "pruned.json").predict(x)).all()
    # the draw is the one the run trained on (the KDE draw of a default GFNN run, not all rows) ...
    from gfnn.locomotion.experts import expert_usage, trained_draw
    from gfnn.locomotion.train import LocomotionTrainConfig, build_model
    from gfnn.train.trainer import regularised_parameters

    d = trained_draw(out)
    run = json.loads((out / "run.json").read_text())
    assert len(d["indices"]) == run["train_examples_used"] == 500 < len(d["x"])
    # ... and the L2 coefficient is the trainer's (lambda / number of regularised weights)
    n = sum(p.numel() for _, p in regularised_parameters(build_model(LocomotionTrainConfig(model="gfnn", hidden=(8, 8)))))
    assert expert_usage(out, gradient_batches=2)["l2_coefficient"] == pytest.approx(1.0 / n)
    # a changed draw is refused, naming the folder
    run2 = {**run, "restructure": {**run["restructure"], "n_distinct": -1}}
    (out / "run.json").write_text(json.dumps(run2))
    with pytest.raises(ValueError, match="n_distinct"):
        trained_draw(out)
    (out / "run.json").write_text(json.dumps(run))
    r = runner.invoke(app, ["prune", str(out), "--out", str(out / "model")])      # would overwrite its source
    assert r.exit_code != 0 and "overwrite" in r.output
    r = runner.invoke(app, ["prune", str(out), "--threshold", "2", "--out", str(tmp_path / "p2")])
    assert r.exit_code != 0 and "threshold" in r.output
    r = runner.invoke(app, ["prune", str(tmp_path), "--out", str(tmp_path / "p3")])
    assert r.exit_code != 0 and "run folder" in r.output


def test_bad_options_are_reported(tmp_path):
    r = runner.invoke(app, ["train", "--model", "pfnn", "--out", str(tmp_path / "x")])
    assert r.exit_code != 0 and "model must be one of" in r.output
    r = runner.invoke(app, ["train", "--hidden", "a,b", "--out", str(tmp_path / "x")])
    flat = " ".join(r.output.replace("│", " ").split())   # rich wraps the message to the terminal's width
    assert r.exit_code == 2 and "expected comma-separated integers, got 'a,b'" in flat, r.output
    r = runner.invoke(app, ["train", "--model", "mann8", "--grid-smoothness", "5", "--out", str(tmp_path / "x")])
    assert r.exit_code == 2 and "needs the gfnn model" in " ".join(r.output.replace("│", " ").split()), r.output


def test_features_command_prints_the_layout():
    r = runner.invoke(app, ["features"])
    assert r.exit_code == 0 and "input: 210 columns" in r.output and "output: 351 columns" in r.output


def test_bvh_folder_source_matches_the_clips(tmp_path):
    from gfnn.locomotion.dataset import build_dataset
    from gfnn.locomotion.features import extract_features
    from gfnn.motion import save_bvh
    from gfnn.motion.procedural import generate

    clips = [generate(minutes=0.15, seed=s).motion for s in (1, 2, 3)]
    for i, m in enumerate(clips):
        save_bvh(m, tmp_path / f"take{i}.bvh")
    d = build_dataset(str(tmp_path), test_fraction=0.34)
    assert d.x_train.shape[1] == 210 and len(d.clips_test) == 1 and len(d.clips_train) == 2
    i = int(d.clips_test[0][-1])
    ref = extract_features(clips[i])
    np.testing.assert_allclose(d.x_test, ref.x, atol=2e-2)
    np.testing.assert_allclose(d.y_test, ref.y, atol=2e-2)
    assert d.source["test_fraction"] == 0.34 and d.source["split_seed"] == 0   # the split it used
    # a bare folder splits by the caller's seed (--data-seed), not a fixed one
    assert len({tuple(build_dataset(str(tmp_path), test_fraction=0.34, seed=s).clips_test) for s in range(6)}) > 1
    # a dataset TOML without [roles] on the dog's skeleton: the dog's roles, the TOML's split
    (tmp_path / "dataset.toml").write_text('path = "."\n[split]\ntest_fraction = 0.34\nseed = 3\n')
    t = build_dataset(str(tmp_path / "dataset.toml"))
    assert t.source["test_fraction"] == 0.34 and t.source["split_seed"] == 3 and len(t.clips_test) == 1
    assert t.x_train.shape[1] == 210


def test_controller_runs_cubic_linear_and_constant_runtimes(tmp_path):
    import warnings

    from gfnn.locomotion.controller import ControllerConfig, Stick, load_controller
    from gfnn.locomotion.train import bake_model_file

    out, _ = _train(tmp_path, "gfnn", 2)
    files = {"cubic": out / "model.json",
             "linear": bake_model_file(out / "model.json", 7, "linear", tmp_path / "lin7"),
             "constant": bake_model_file(out / "model.json", 9, "constant", tmp_path / "const9")}
    for mode, f in files.items():
        c = load_controller(f, config=ControllerConfig(diverge_bone_ratio=(0.0, 1e9)))
        assert c.model.mode == mode
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            frames = c.rollout(Stick(0.2, 120.0), 12)
        assert all(np.isfinite(f.joint_positions).all() for f in frames)


def test_stream_command_emits_json_frames_and_survives_bad_control(tmp_path):
    out, _ = _train(tmp_path, "gfnn", 2)
    lines = '{"direction": 0.3, "speed": 120}\nnot json\n{"direction": NaN, "speed": 1e9}\n'
    r = runner.invoke(app, ["stream", str(out / "model.json"), "--frames", "5"], input=lines)
    assert r.exit_code == 0, r.output
    recs = [json.loads(line) for line in r.stdout.splitlines() if line.startswith("{")]
    assert [f["frame"] for f in recs] == [1, 2, 3, 4, 5]
    assert all(np.isfinite(np.asarray(f["joints"])).all() and len(f["joints"]) == 27 for f in recs)
    err = r.stderr.splitlines()
    assert any("ignored control line 'not json'" in e for e in err)
    assert any(e.startswith("warning (ControlWarning, frame 2)") for e in err), err   # the NaN direction
    rep = json.loads(next(e for e in err if e.startswith("report "))[len("report "):])
    assert rep["frames"] == 5 and rep["control_ignored"] + rep["control_clamped"] >= 1
    assert rep["warnings"]["ControlWarning"] >= 1


def test_locomotion_gamma_exports_to_onnx(tmp_path):
    ort = pytest.importorskip("onnxruntime")
    pytest.importorskip("onnx")
    from gfnn.io import export_onnx
    from gfnn.locomotion.features import future_columns
    from gfnn.runtime import load_runtime

    out, _ = _train(tmp_path, "gfnn", 2)
    p = export_onnx(out / "model.json", tmp_path / "m.onnx")
    rt = load_runtime(out / "model.json")
    d = np.load(out / "data.npz", allow_pickle=False)
    x = d["x_test"][:16].astype(np.float32)
    x[0, future_columns()] = 0.0                       # standing still: eq. 4.2's eps
    x[1, future_columns()] = np.linspace([0, 0], [-50, 1e-6], 6).ravel()   # straight back
    s = ort.InferenceSession(str(p))
    y = s.run(None, {s.get_inputs()[0].name: x})[0]
    np.testing.assert_allclose(y, rt.predict(x), atol=1e-4, rtol=1e-4)


def test_evaluate_cli_rolling_start_clamp_and_start_test(tmp_path):
    out, _ = _train(tmp_path, "gfnn", 2)
    ev = tmp_path / "ev"
    r = runner.invoke(app, ["evaluate", str(out / "model.json"), "--out", str(ev), "--free-minutes", "0.01",
                            "--free-seeds", "0", "--rolling-start", str(out / "data.npz"), "--clamp-gamma",
                            "--start-test", "--no-bvh"])
    assert r.exit_code == 0, r.output + repr(r.exception)
    assert set(json.loads(r.stdout)) == {"path", "speed", "completed", "lap_time_s"}   # stdout: JSON only
    said = r.stderr.splitlines()                                                       # stderr: each stage
    assert said[0].startswith("evaluation lap of gfnn") and said[1] == "free rollout 1/1: 0.01 min of random control (seed 0)..."
    e = json.loads((ev / "eval.json").read_text())
    assert e["setting"] == "clamped" and e["start_input"] is not None and e["gamma_support"]
    assert "start_test" in e and len(e["free_rollouts"]) == 1
    r = runner.invoke(app, ["evaluate", str(out / "model.json"), "--out", str(ev), "--rolling-start",
                            str(tmp_path / "missing.npz")])
    assert r.exit_code != 0 and "missing.npz" in r.output
    (tmp_path / "junk.npz").write_bytes(b"not an npz")
    r = runner.invoke(app, ["evaluate", str(out / "model.json"), "--out", str(ev), "--rolling-start",
                            str(tmp_path / "junk.npz")])
    said = " ".join(re.sub(r"[│╭╮╰╯─]", " ", r.output).split())             # rich wraps the box
    assert r.exit_code == 2 and "junk.npz: not a readable locomotion dataset file" in said   # a usage error


def run_axes(out):
    return json.loads((out / "run.json").read_text())["axes"]


def test_fit_axes_training_writes_the_fitted_gamma_and_exports(tmp_path):
    from gfnn.locomotion.gamma import fitted_axes
    from gfnn.runtime import load_runtime

    out, _ = _train(tmp_path, "gfnn", 2, "--fit-axes")
    rt = load_runtime(out / "model.json")
    meta = rt.header["meta"]["locomotion"]
    d = np.load(out / "data.npz", allow_pickle=False)
    ax = fitted_axes(d["x_train"])
    assert meta["axes_fitted"] and meta["v_max"] == ax["v_max"] and meta["a_max"] == pytest.approx(ax["a_max"])
    assert rt.gamma_fn.v_max == ax["v_max"] and rt.gamma_fn.a_max == pytest.approx(ax["a_max"])
    sup = meta["gamma_support"]
    g = rt.gamma_fn.numpy(d["x_train"].astype(np.float32), None)
    assert min(sup["lo"]) == pytest.approx(float(g[:, 0].min()), abs=1e-6)
    # the procedural dog never turns more than ~95 deg off its path: the axis is narrowed, and the
    # data reach both of its ends (1 % beyond them is clipped)
    assert ax["a_max"] < np.radians(120) and run_axes(out)["fitted"]
    assert g[:, 0].min() < 0.2 and g[:, 0].max() > 0.8 and ((g[:, 0] == 0) | (g[:, 0] == 1)).mean() < 0.03
    r = runner.invoke(app, ["train", "--model", "gfnn", "--fit-axes", "--a-max", "90", "--out", str(tmp_path / "x")])
    assert r.exit_code != 0 and "exclude each other" in r.output
    ort = pytest.importorskip("onnxruntime")
    pytest.importorskip("onnx")
    from gfnn.io import export_onnx

    p = export_onnx(out / "model.json", tmp_path / "fit.onnx")
    x = d["x_test"][:16].astype(np.float32)
    s = ort.InferenceSession(str(p))
    np.testing.assert_allclose(s.run(None, {s.get_inputs()[0].name: x})[0], rt.predict(x), atol=1e-4, rtol=1e-4)


def test_direction_envelope_trains_writes_its_envelope_and_exports_to_onnx(tmp_path):
    from gfnn.runtime import load_runtime

    out, _ = _train(tmp_path, "gfnn", 2, "--fit-envelope")
    rt = load_runtime(out / "model.json")
    meta = rt.header["meta"]["locomotion"]
    env = rt.gamma_fn.a_envelope
    assert env is not None and meta["a_envelope"]["a"] == env["a"] and len(env["v"]) == 10
    d = np.load(out / "data.npz", allow_pickle=False)
    x = d["x_test"][:16].astype(np.float32)
    g = rt.gamma_fn.numpy(x, None)
    assert ((g >= 0) & (g <= 1)).all()
    r = runner.invoke(app, ["train", "--model", "gfnn", "--out", str(tmp_path / "bad"), "--fit-envelope",
                            "--fit-axes", "--steps", "1"])
    assert r.exit_code != 0 and "excludes" in r.output
    if importlib.util.find_spec("onnxruntime") and importlib.util.find_spec("onnx"):
        import onnxruntime as ort

        from gfnn.io import export_onnx

        p = export_onnx(out / "model.json", tmp_path / "m.onnx")
        s = ort.InferenceSession(str(p))
        y = s.run(None, {s.get_inputs()[0].name: x})[0]
        np.testing.assert_allclose(y, rt.predict(x), atol=1e-4, rtol=1e-4)


def test_experiment_settings_option_is_validated(tmp_path):
    r = runner.invoke(app, ["experiment", "--root", str(tmp_path), "--datasets", "synthetic", "--entries", "mann8",
                            "--seeds", "0", "--settings", "rolling,fast", "--dry-run"])
    msg = " ".join(r.output.replace("│", " ").split())                 # the error box wraps lines
    assert r.exit_code != 0 and "fast" in msg and "rolling, idle, limited, clamped" in msg
    r = runner.invoke(app, ["experiment", "--root", str(tmp_path), "--datasets", "synthetic", "--entries", "mann8",
                            "--seeds", "0", "--settings", "limited,rolling", "--dry-run"])
    assert r.exit_code == 0 and "synthetic" in r.output and "mann8" in r.output


def test_render_labels_name_what_differs_between_the_paths(tmp_path):
    from gfnn.locomotion.cli import distinct_labels

    r = tmp_path / "runs" / "dog"
    lap = "seed2/eval/evaluation_lap.bvh"
    assert distinct_labels([r / "gfnn_cubic_3x3" / lap, r / "mann8" / lap]) == ["gfnn_cubic_3x3", "mann8"]
    assert distinct_labels([r / "gfnn" / "seed0/eval/x.bvh", r / "mann8" / "seed2/eval/x.bvh"]) == [
        "gfnn/seed0", "mann8/seed2"]
    assert distinct_labels([r / "a.bvh", r / "b.bvh"]) == ["a", "b"]
    assert distinct_labels([r / "a.bvh", r / "a.bvh"]) == ["a (1)", "a (2)"]
    assert distinct_labels([r / "mann8" / lap]) == ["seed2"]


def test_damaged_dataset_cache_is_named_and_rebuilt(tmp_path, caplog):
    import logging

    from gfnn.locomotion.dataset import LocomotionData

    out, _ = _train(tmp_path, "gfnn", 2)
    good = LocomotionData.load(out / "data.npz")
    (tmp_path / "junk.npz").write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(ValueError, match=r"junk\.npz: not a readable locomotion dataset file"):
        LocomotionData.load(tmp_path / "junk.npz")
    np.savez(tmp_path / "other.npz", x_train=good.x_train)
    with pytest.raises(ValueError, match=r"other\.npz.*no array\(s\) y_train"):
        LocomotionData.load(tmp_path / "other.npz")
    (out / "data.npz").write_bytes((out / "data.npz").read_bytes()[:1000])    # truncated by a crash
    with caplog.at_level(logging.WARNING):
        _train(tmp_path, "gfnn", 2, "--force")                                # same folder: rebuilt
    assert any("rebuilding the dataset" in r.getMessage() for r in caplog.records)
    again = LocomotionData.load(out / "data.npz")
    np.testing.assert_array_equal(again.x_train, good.x_train)


def test_controller_errors_name_the_model_file(tmp_path):
    from gfnn.locomotion.controller import ControllerConfig, load_controller

    out, _ = _train(tmp_path, "mann8", 2)
    with pytest.raises(ValueError, match=r"mann8[/\\]model\.json: clamp_gamma needs a GFNN"):
        load_controller(out / "model.json", config=ControllerConfig(clamp_gamma=True))
    h = json.loads((out / "model.json").read_text())
    del h["meta"]["locomotion"]["initial_input"]
    (out / "model.json").write_text(json.dumps(h))
    with pytest.raises(ValueError, match=r"model\.json: no initial_input given and the model file has none"):
        load_controller(out / "model.json")


def test_data_command_draws_one_gamma_panel_per_gait(tmp_path, monkeypatch):
    import gfnn.locomotion.evaluate as ev
    from gfnn.motion.procedural import LABEL_NAMES

    drawn = {}
    real = ev.plot_gamma

    def spy(out, groups, **kw):
        drawn.update(groups)
        return real(out, groups, **kw)

    monkeypatch.setattr(ev, "plot_gamma", spy)
    r = runner.invoke(app, ["data", "--data", "synthetic", "--out", str(tmp_path), "--minutes", "0.5",
                            "--kde-n", "300"])
    assert r.exit_code == 0, r.output
    assert all((tmp_path / f).is_file() for f in ("gamma.png", "density.png", "kde.json"))
    gaits = [k for k in drawn if k != "all"]
    assert len(gaits) >= 2 and set(gaits) <= set(LABEL_NAMES)      # half a minute shows several gaits
    assert sum(len(drawn[k]) for k in gaits) == len(drawn["all"])   # every example in one gait panel
    v = {k: float(np.mean(drawn[k][:, 1])) for k in gaits}           # gamma_2: the velocity coordinate
    fast = [k for k in ("canter", "gallop") if k in v]
    if "walk" in v and fast:                                          # the labels sit on their examples
        assert v["walk"] < v[fast[0]]
    # a model's own grid coordinates: a narrower direction axis spreads gamma_1 wider
    out, _ = _train(tmp_path, "gfnn", 2, "--a-max", "60")
    wide = drawn["all"].copy()
    r = runner.invoke(app, ["data", "--data", "synthetic", "--out", str(tmp_path / "m"), "--minutes", "0.5",
                            "--kde-n", "300", "--axes-from", str(out / "model.json")])
    assert r.exit_code == 0, r.output
    assert np.std(drawn["all"][:, 0]) > np.std(wide[:, 0])
    m8, _ = _train(tmp_path, "mann8", 2)
    r = runner.invoke(app, ["data", "--data", "synthetic", "--out", str(tmp_path / "m"), "--minutes", "0.5",
                            "--axes-from", str(m8 / "model.json")])
    assert r.exit_code != 0 and "not a GFNN model file" in r.output


def _takes(folder, n=3, short=False):
    from gfnn.motion import save_bvh
    from gfnn.motion.procedural import generate

    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        save_bvh(generate(minutes=0.15, seed=i + 1).motion, folder / f"take{i}.bvh")
    if short:   # 1 s at 24 fps: shorter than one example's window (46 frames)
        save_bvh(generate(minutes=0.15, seed=9).motion.trim(0, 24), folder / "dash.bvh")
    return folder


def test_bvh_folder_takes_convert_dogs_split_and_names_short_clips(tmp_path, caplog):
    """A convert-dog folder's split.json is the split (it was ignored for a 0.15 split of our
    own); a clip too short for one example is named, not silently left out."""
    from gfnn.locomotion.dataset import build_dataset

    folder = _takes(tmp_path / "d", short=True)
    (folder / "split.json").write_text(json.dumps({"train": ["take0", "take2", "dash"], "test": ["take1"]}))
    with caplog.at_level("WARNING", logger="gfnn.locomotion"):
        d = build_dataset(str(folder), test_fraction=0.5)
    assert d.clips_test == ["take1"] and d.clips_train == ["take0", "take2"]
    assert d.source["split_file"] == str(folder / "split.json") and "test_fraction" not in d.source
    assert d.source["too_short_clips"] == ["dash"]
    assert any("dash" in r.getMessage() and "left out" in r.getMessage() for r in caplog.records)
    (folder / "split.json").write_text(json.dumps({"train": ["take0"], "test": ["take7"]}))
    with pytest.raises(ValueError, match=r"split\.json: field 'test' names take\(s\) the folder has no BVH of: take7"):
        build_dataset(str(folder))
    (folder / "split.json").write_text(json.dumps({"train": "take0", "test": []}))
    with pytest.raises(ValueError, match=r"split\.json: field 'train' must be a list of take names"):
        build_dataset(str(folder))


def test_dataset_toml_fps_other_than_the_features_rate_is_named(tmp_path, caplog):
    from gfnn.locomotion.dataset import build_dataset

    folder = _takes(tmp_path / "d", n=2)
    (folder / "dataset.toml").write_text('path = "."\nfps = 30\n[split]\ntest_fraction = 0.5\n')
    with caplog.at_level("WARNING", logger="gfnn.locomotion"):
        d = build_dataset(str(folder / "dataset.toml"))
    assert d.spec.fps == 24
    assert any("fps = 30 ignored" in r.getMessage() for r in caplog.records)


def test_train_cli_refuses_to_replace_a_model_and_reports_bad_data_in_one_line(tmp_path):
    out, _ = _train(tmp_path, "mann8", 2)
    before = (out / "model.safetensors").read_bytes()
    args = ["train", "--model", "mann8", "--steps", "2", "--out", str(out), "--minutes", "0.4",
            "--test-minutes", "0.2", "--hidden", "8,8", "--no-progress"]
    r = runner.invoke(app, args)
    assert r.exit_code == 2 and "already holds a trained model" in r.output and "--force" in r.output
    assert (out / "model.safetensors").read_bytes() == before
    r = runner.invoke(app, [*args, "--force", "--seed", "5"])
    assert r.exit_code == 0, r.output
    assert (out / "model.safetensors").read_bytes() != before
    # a malformed BVH: the reader's message (file and line), exit 2, no empty output folder left
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "a.bvh").write_text("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition "
                               "Zposition\n End Site\n {\n OFFSET 0 1 0\n }\n}\nMOTION\nFrames: 1\n"
                               "Frame Time: 0.04\n0 0\n")
    r = runner.invoke(app, ["train", "--data", str(bad), "--out", str(tmp_path / "new"), "--steps", "2"])
    assert r.exit_code == 2 and (r.exception is None or isinstance(r.exception, SystemExit))
    last = r.output.strip().splitlines()[-1]
    assert last.startswith("cannot train: ") and "a.bvh, line 14" in last and "Traceback" not in r.output
    assert not (tmp_path / "new").exists()
    r = runner.invoke(app, ["train", "--data", str(bad / "a.bvh"), "--out", str(tmp_path / "new"), "--steps", "2"])
    assert r.exit_code == 2 and "a single file; give the folder" in r.output


def test_evaluate_cli_names_a_model_that_is_not_a_locomotion_controller(tmp_path):
    from gfnn.io import save_model
    from gfnn.io.examples import example_predictor

    save_model(tmp_path / "m", example_predictor("linear"))
    r = runner.invoke(app, ["evaluate", str(tmp_path / "m.json"), "--out", str(tmp_path / "e"), "--free-minutes", "0"])
    assert r.exit_code == 2 and "cannot evaluate: " in r.output and "not a locomotion model" in r.output, r.output
    assert "gfnn locomotion train" in r.output


def test_test_fraction_says_when_something_else_decides_the_split(tmp_path):
    """--test-fraction is said to be unused where the data decides its own split (the run's
    config records the argument; data.source the split used)."""
    from gfnn.locomotion.dataset import split_decided_by

    folder = _takes(tmp_path / "d", n=2)
    assert split_decided_by(str(folder)) is None and split_decided_by("dog") is None
    (folder / "split.json").write_text(json.dumps({"train": ["take0"], "test": ["take1"]}))
    assert str(folder / "split.json") in split_decided_by(str(folder))
    (folder / "dataset.toml").write_text('path = "."\n[split]\ntest_fraction = 0.5\n')
    assert "dataset.toml's [split]" in split_decided_by(str(folder))       # the TOML wins over split.json
    assert "dataset.toml's [split]" in split_decided_by(str(folder / "dataset.toml"))
    assert "--test-minutes" in split_decided_by("synthetic")
    r = runner.invoke(app, ["train", "--model", "mann8", "--steps", "1", "--out", str(tmp_path / "o"), "--minutes",
                            "0.4", "--test-minutes", "0.2", "--hidden", "8,8", "--no-progress", "--test-fraction", "0.3"])
    assert r.exit_code == 0, r.output
    assert "note: --test-fraction 0.3 is not used: the synthetic data's own test set" in r.output
    r = runner.invoke(app, ["train", "--model", "mann8", "--steps", "1", "--out", str(tmp_path / "p"), "--minutes",
                            "0.4", "--test-minutes", "0.2", "--hidden", "8,8", "--no-progress"])
    assert r.exit_code == 0 and "--test-fraction" not in r.output


def test_only_rank_0_writes_the_model_and_run_json(tmp_path, monkeypatch):
    """Under torchrun every rank runs the command; ranks other than 0 (whose loss history
    after a resume is empty) write neither model.* nor run.json: each rank wrote them before,
    and whichever wrote run.json last decided what it recorded."""
    monkeypatch.setenv("RANK", "1")   # no process group here: is_main reads torchrun's RANK
    out, summary = _train(tmp_path, "mlp", 4)
    assert summary["steps"] == 4
    assert not (out / "model.json").exists() and not (out / "run.json").exists()
    monkeypatch.setenv("RANK", "0")
    out, _ = _train(tmp_path, "mlp", 4)
    assert (out / "model.json").is_file() and (out / "run.json").is_file()
