"""``gfnn gesture`` end to end on tiny takes: generate, train, evaluate, export, plot, errors."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from gfnn.cli import app

runner = CliRunner()


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    d = tmp_path_factory.mktemp("gesture_cli")
    r = runner.invoke(app, ["gesture", "generate", str(d / "takes"), "--takes", "3", "--seconds", "8", "--seed", "1"])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["gesture", "generate", str(d / "idle"), "--takes", "1", "--seconds", "10", "--idle"])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["gesture", "train", "--out", str(d / "run"), "--data", str(d / "takes"),
                            "--epochs", "2", "--hidden", "8,8", "--val-fraction", "0.34"])
    assert r.exit_code == 0, r.output
    return d


def test_generate_writes_takes(workspace):
    assert len(list((workspace / "takes").glob("*.npz"))) == 3
    assert len(list((workspace / "idle").glob("*.npz"))) == 1


def test_train_writes_a_model_with_provenance(workspace):
    h = json.loads((workspace / "run" / "model.json").read_text())
    assert h["model"]["hidden"] == [8, 8]
    assert h["meta"]["data"]["takes"] == 3 and h["meta"]["train"]["epochs"] == 2
    r = runner.invoke(app, ["gesture", "train", "--out", str(workspace / "run"), "--data", str(workspace / "takes"),
                            "--epochs", "2", "--hidden", "8,8", "--val-fraction", "0.34", "--resume"])
    assert r.exit_code == 0, r.output  # nothing left to do: resumes at the end
    before = (workspace / "run" / "model.safetensors").read_bytes()
    r = runner.invoke(app, ["gesture", "train", "--out", str(workspace / "run"), "--data", str(workspace / "takes"),
                            "--epochs", "2", "--hidden", "8,8"])
    assert r.exit_code == 2 and "already holds a trained model" in r.output and "--force" in r.output
    assert (workspace / "run" / "model.safetensors").read_bytes() == before   # not replaced


def test_train_without_validation_takes_says_so(workspace, tmp_path):
    r = runner.invoke(app, ["gesture", "train", "--out", str(tmp_path / "nv"), "--data", str(workspace / "takes"),
                            "--epochs", "1", "--hidden", "8,8", "--val-fraction", "0"])
    assert r.exit_code == 0, r.output
    assert "no validation takes: --val-fraction 0.0 of 3 take(s)" in r.output and "val none" in r.output


def test_evaluate_json_has_the_spec_keys(workspace):
    r = runner.invoke(app, ["gesture", "evaluate", str(workspace / "run" / "model.json"), "--test",
                            str(workspace / "takes"), "--idle", str(workspace / "idle"), "--json"])
    assert r.exit_code == 0, r.output
    res = json.loads(r.output)
    assert set(res["classes"]) == {"Up", "Up-right", "Right", "Down-right", "Down", "Down-left", "Left",
                                   "Up-left", "No gesture"}  # Table 5-1's names (SPEC)
    for v in res["classes"].values():
        assert set(v) >= {"precision", "recall", "most_correct"}
        for k in ("precision", "recall", "most_correct"):
            assert v[k] is None or 0 <= v[k] <= 1
    assert 0 <= res["progress_mae_mid"] <= 1
    assert res["false_triggers_per_idle_min"] >= 0
    r = runner.invoke(app, ["gesture", "evaluate", str(workspace / "run" / "model.json"), "--test",
                            str(workspace / "takes")])
    assert r.exit_code == 0 and "No gesture" in r.output
    assert "false triggers per idle minute not measured (no idle takes: --idle DIR)" in r.output   # not "None"


def test_export_and_plot(workspace):
    pytest.importorskip("onnx")
    r = runner.invoke(app, ["gesture", "export", str(workspace / "run" / "model.json"), "--onnx",
                            str(workspace / "g.onnx")])
    assert r.exit_code == 0, r.output
    assert (workspace / "g.onnx").stat().st_size > 1000
    take = sorted((workspace / "takes").glob("*.npz"))[0]
    r = runner.invoke(app, ["gesture", "plot", str(workspace / "run" / "model.json"), str(take), "--out",
                            str(workspace / "t.png")])
    assert r.exit_code == 0, r.output
    assert (workspace / "t.png").read_bytes()[:4] == b"\x89PNG"


def test_errors_are_clear(workspace, tmp_path):
    r = runner.invoke(app, ["gesture", "train", "--out", str(tmp_path / "x"), "--data", str(tmp_path / "none")])
    assert r.exit_code == 2 and "not a folder of takes" in r.output
    (tmp_path / "empty").mkdir()
    r = runner.invoke(app, ["gesture", "evaluate", str(workspace / "run" / "model.json"), "--test",
                            str(tmp_path / "empty")])
    assert r.exit_code == 2 and "no *.npz or *.csv" in r.output
    r = runner.invoke(app, ["gesture", "evaluate", str(tmp_path / "missing.json")])
    assert r.exit_code == 2 and "no such model file" in r.output
    r = runner.invoke(app, ["gesture", "evaluate", str(workspace / "run" / "model.json"), "--label-onset", "later"])
    assert r.exit_code == 2 and "label_onset" in r.output
    r = runner.invoke(app, ["gesture", "train", "--out", str(tmp_path / "y"), "--data", str(workspace / "takes"),
                            "--arch", "lstm"])
    assert r.exit_code == 2 and "dilated, window, frame" in r.output


def test_train_a_baseline_architecture(workspace):
    d = workspace / "frame_run"
    r = runner.invoke(app, ["gesture", "train", "--out", str(d), "--data", str(workspace / "takes"),
                            "--epochs", "1", "--hidden", "8,8", "--val-fraction", "0.34", "--arch", "frame"])
    assert r.exit_code == 0, r.output
    assert json.loads((d / "model.json").read_text())["model"]["arch"] == "frame"
    r = runner.invoke(app, ["gesture", "evaluate", str(d / "model.json"), "--test", str(workspace / "takes"), "--json"])
    assert r.exit_code == 0, r.output


def test_from_bvh(tmp_path, arms):
    from gfnn.motion import save_bvh

    save_bvh(arms(), tmp_path / "a.bvh")
    (tmp_path / "s.csv").write_text("start_s,end_s,label\n0.2,0.5,up\n")
    r = runner.invoke(app, ["gesture", "from-bvh", str(tmp_path / "a.bvh"), str(tmp_path / "a.npz"), "--segments",
                            str(tmp_path / "s.csv")])
    assert r.exit_code == 0, r.output
    assert "1 gesture" in r.output and "1 gestures" not in r.output and (tmp_path / "a.npz").exists()
    assert "warning" not in r.output
    r = runner.invoke(app, ["gesture", "from-bvh", str(tmp_path / "a.bvh"), str(tmp_path / "m.npz"), "--units", "m"])
    assert r.exit_code == 0 and f"warning: {tmp_path / 'a.bvh'}: the hands are a median" in r.output   # cm read as m
    r = runner.invoke(app, ["gesture", "from-bvh", str(tmp_path / "a.bvh"), str(tmp_path / "b.npz"), "--head", "Nope"])
    assert r.exit_code == 2 and "no joint 'Nope'" in r.output and "--head" in r.output and 'KeyError' not in r.output
    assert not r.output.startswith('"')   # not a KeyError's quoted repr


def test_train_says_when_a_take_looks_like_metres(workspace, tmp_path):
    """A CSV take in metres read as cm trains, with a `warning:` line naming the file and --units m."""
    from gfnn.gesture.recording import CSV_POSE_COLUMNS

    takes = tmp_path / "m"
    takes.mkdir()
    pose = [0, 1.6, 0, 0, 0, 0, 1] + [0.1, 1.2, 0.4, 0, 0, 0, 1] * 2
    for n in range(2):
        rows = [[i / 90, *pose, "none"] for i in range(200)]
        (takes / f"t{n}.csv").write_text(",".join(("t", *CSV_POSE_COLUMNS, "label")) + "\n"
                                         + "".join(",".join(str(v) for v in r) + "\n" for r in rows))
    r = runner.invoke(app, ["gesture", "train", "--out", str(tmp_path / "run"), "--data", str(takes),
                            "--epochs", "1", "--hidden", "8,8", "--val-fraction", "0.5"])
    assert r.exit_code == 0, r.output
    assert f"warning: {takes / 't0.csv'}: the hands are a median" in r.output and "--units m" in r.output
    assert "RecordingWarning" not in r.output
    assert "hold no strike at all" in r.output                 # the takes are idle only: said so


def test_a_run_folder_and_output_paths(workspace, tmp_path):
    """Review 4: the gesture commands take the run folder as the model, as fight does; an
    output path that is a folder or has the wrong suffix is named before any work."""
    run = workspace / "run"
    r = runner.invoke(app, ["gesture", "evaluate", str(run), "--test", str(workspace / "takes"), "--json"])
    assert r.exit_code == 0, r.output
    (tmp_path / "d").mkdir()
    for args, needle in ((["export", str(run), "--onnx", str(tmp_path / "d")], "a folder; give the file"),
                         (["export", str(run), "--onnx", str(tmp_path / "m.bin")], "must end in .onnx"),
                         (["plot", str(run), str(next((workspace / "takes").glob("*.npz"))), "--out", str(tmp_path / "d")],
                          "a folder; give the file")):
        r = runner.invoke(app, ["gesture", *args])
        assert r.exit_code == 2 and needle in r.output, (args, r.output)
