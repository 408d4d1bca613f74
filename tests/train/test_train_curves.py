"""``gfnn model curves``: the training and validation losses of real run folders."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from gfnn.nn.cli import app
from gfnn.train import TrainConfig, train
from gfnn.train.logs import val_curve
from gfnn.train.plot import CurveError, load_curves, run_label

from train_helpers import make_data, make_model

FAST = dict(progress=False, log_every=25, val_every=50, checkpoint_every=100)
runner = CliRunner(env={"COLUMNS": "200"})


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("curves")
    data, val = make_data(256, 0), make_data(128, 1)
    train(make_model(0), data, TrainConfig(steps=200, lr=3e-3, **FAST), val_data=val, out_dir=root / "a" / "seed0")
    train(make_model(1), data, TrainConfig(steps=100, lr=3e-3, **FAST), out_dir=root / "b")   # no validation
    return root


def test_curves_read_what_the_trainer_logged(runs):
    c = load_curves([runs / "a" / "seed0", runs / "b" / "train_log.csv"])
    assert list(c) == ["a/seed0", "b"]
    a, b = c["a/seed0"], c["b"]
    assert a["step"].tolist() == list(range(25, 201, 25)) and a["loss"][-1] < a["loss"][0]
    assert a["val_step"].tolist() == [50, 100, 150, 200] and a["val_loss"].tolist() == [v for _, v in
                                                                                     val_curve(runs / "a" / "seed0")]
    assert len(b["val_step"]) == 0 and b["step"][-1] == 100
    twice = load_curves([runs / "b", runs / "b"])
    assert list(twice) == ["b", "b (2)"]
    assert run_label(runs / "a" / "seed0") == "a/seed0" and run_label(runs / "b") == "b"


def test_cli_plots_and_summarises(runs, tmp_path):
    out = tmp_path / "c.png"
    r = runner.invoke(app, ["curves", str(runs / "a" / "seed0"), str(runs / "b"), "--out", str(out), "--title", "t"])
    assert r.exit_code == 0, r.output
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "a/seed0: step 200" in r.output and "lowest validation" in r.output
    assert "b: step 100" in r.output and "no validation rows" in r.output
    r = runner.invoke(app, ["curves", str(runs / "a" / "seed0"), "--out", str(tmp_path / "c.svg"), "--linear"])
    assert r.exit_code == 0 and (tmp_path / "c.svg").read_text().lstrip().startswith("<?xml")


def test_cli_names_what_is_wrong(runs, tmp_path):
    r = runner.invoke(app, ["curves", str(tmp_path), "--out", str(tmp_path / "c.png")])
    assert r.exit_code != 0 and f"{tmp_path}: no train_log.csv" in r.output
    (tmp_path / "train_log.csv").write_text("step,loss,l2,val_loss,lr,samples_per_s,wall_time,smooth\n")
    with pytest.raises(CurveError, match="no complete rows"):
        load_curves([tmp_path])
    r = runner.invoke(app, ["curves", str(runs / "b"), "--out", str(tmp_path / "c.jpg")])
    assert r.exit_code != 0 and ".png, .svg or .pdf" in r.output and not (tmp_path / "c.jpg").exists()
