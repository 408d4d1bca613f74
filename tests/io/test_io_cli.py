"""``gfnn model ...`` commands through typer's CliRunner."""

import json

import numpy as np
import onnx
import torch
from typer.testing import CliRunner

from gfnn.io import load_model, save_model
from gfnn.io.examples import example_predictor
from gfnn.nn.cli import app

runner = CliRunner(env={"COLUMNS": "200"})  # errors unwrapped, whatever the terminal


def test_cli_info_exports_and_bake(tmp_path):
    pred = example_predictor("cubic")
    save_model(tmp_path / "m", pred)
    r = runner.invoke(app, ["info", str(tmp_path / "m.json")])
    assert r.exit_code == 0, r.output
    assert "gfnn  6 -> 16 -> 16 -> 4" in r.output and "3x4" in r.output and "sigmoid" in r.output
    r = runner.invoke(app, ["info", str(tmp_path / "m"), "--json"])
    info = json.loads(r.output)
    assert info["params"] == sum(p.numel() for p in pred.model.parameters())

    r = runner.invoke(app, ["export-onnx", str(tmp_path / "m.json"), "--opset", "15", "--out", str(tmp_path / "m.onnx")])
    assert r.exit_code == 0, r.output
    assert "onnxruntime vs torch" in r.output
    assert onnx.load(str(tmp_path / "m.onnx")).opset_import[0].version == 15

    r = runner.invoke(app, ["export-bin", str(tmp_path / "m.json"), "--out", str(tmp_path / "raw"), "--float16"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "raw" / "weights_f16.bin").exists()

    r = runner.invoke(app, ["bake", str(tmp_path / "m.json"), "--sizes", "5,5", "--mode", "linear", "--out", str(tmp_path / "b")])
    assert r.exit_code == 0, r.output
    b = load_model(tmp_path / "b.json")
    assert b.model.mode == "linear" and b.model.grid_sizes == (5, 5) and b.meta["baked"]["sizes"] == [5, 5]
    # the baked model equals the cubic one at its own grid points (gamma == knots)
    with torch.no_grad():
        x = torch.from_numpy(pred.example_inputs[:1]).repeat(2, 1)
        xn = pred.input_norm(x)
        g = torch.tensor([[0.25, 0.4], [1.0, 0.8]])
        np.testing.assert_allclose(b.forward_normalized(xn, g).numpy(), pred.forward_normalized(xn, g).numpy(), atol=1e-5)
    # one size bakes every dimension (as `gfnn locomotion bake --sizes 7` does); a wrong count is named
    r = runner.invoke(app, ["bake", str(tmp_path / "m.json"), "--sizes", "4", "--out", str(tmp_path / "b4")])
    assert r.exit_code == 0, r.output
    assert load_model(tmp_path / "b4.json").model.grid_sizes == (4, 4)
    r = runner.invoke(app, ["bake", str(tmp_path / "m.json"), "--sizes", "4,4,4", "--out", str(tmp_path / "b3")])
    assert r.exit_code == 2 and "the model's grid has 2 dimension(s)" in r.output


def test_cli_errors_are_clear(tmp_path):
    (tmp_path / "bad.json").write_text("{not json")
    r = runner.invoke(app, ["info", str(tmp_path / "bad.json")])
    assert r.exit_code == 2 and "invalid JSON" in r.output
    save_model(tmp_path / "mlp", example_predictor("mlp"))
    r = runner.invoke(app, ["bake", str(tmp_path / "mlp.json"), "--sizes", "5,5", "--out", str(tmp_path / "x")])
    assert r.exit_code == 2 and "GFNN" in r.output
    r = runner.invoke(app, [])
    assert "info" in r.output and "export-onnx" in r.output


def test_cli_names_bad_options_and_outputs(tmp_path):
    """Review 3: an opset out of range, a folder as the .onnx, a file as the .bin folder, '5,x'
    or a size-1 grid in --sizes, a run folder and a gesture model given as a model file."""
    save_model(tmp_path / "m", example_predictor("cubic"))
    m = str(tmp_path / "m.json")
    (tmp_path / "dir.onnx").mkdir()
    (tmp_path / "file").write_text("x")
    for args, needle in ((["export-onnx", m, "--opset", "21", "--out", str(tmp_path / "a.onnx")], "--opset 21: opset must be"),
                         (["export-onnx", m, "--out", str(tmp_path / "dir.onnx")], "a folder; give the .onnx"),
                         (["export-bin", m, "--out", str(tmp_path / "file")], "a file; give the folder"),
                         (["bake", m, "--sizes", "5,x", "--out", str(tmp_path / "b")], "expected comma-separated integers"),
                         (["bake", m, "--sizes", "1", "--out", str(tmp_path / "b")], "holds one expert")):
        r = runner.invoke(app, args)
        assert r.exit_code == 2 and needle in " ".join(r.output.split()), (args, r.output)
        assert r.exception is None or isinstance(r.exception, SystemExit), r.exception
    assert not (tmp_path / "a.onnx").exists() and not (tmp_path / "b.json").exists()
    r = runner.invoke(app, ["bake", m, "--sizes", "2,2", "--out", str(tmp_path / "c")])
    assert r.exit_code == 0 and "coarser than the model's grid" in r.output
    run = tmp_path / "run"
    run.mkdir()
    (run / "model.json").write_text('{"format": "gfnn-gesture", "format_version": 1}')
    r = runner.invoke(app, ["info", str(run)])
    assert r.exit_code == 2 and "a gesture recogniser" in r.output and "gfnn gesture export" in r.output
