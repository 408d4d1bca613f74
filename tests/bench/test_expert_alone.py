"""benchmarks/expert_alone.py: gamma at a knot is its expert alone, and the shares are the model's."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from gfnn import GFNN
from gfnn.grid import knots as grid_knots
from gfnn.io.modelfile import read_model_file, save_model

@pytest.fixture(scope="module")
def ea(bench_script):
    return bench_script("expert_alone")


def test_shares_match_the_torch_model_at_each_knot(ea, tmp_path):
    torch.manual_seed(0)
    model = GFNN(5, 4, (6, 7), (3, 3), periodic=(False, False), activation="relu", dropout=0.0).eval()
    with torch.no_grad():   # distinct, non-zero biases per expert
        for layer in model.layers:
            layer.bias.normal_()
    save_model(tmp_path / "m", model)
    header, arrays = read_model_file(tmp_path / "m.json")
    # the raw inputs are normalised first: a file with non-trivial statistics (mean 3, std 2)
    arrays = {**arrays, "input_norm.mean": np.full(5, 3.0, np.float32), "input_norm.std": np.full(5, 2.0, np.float32)}
    x = np.random.default_rng(1).normal(3.0, 2.0, size=(50, 5)).astype(np.float32)
    xn = (x - 3.0) / 2.0
    r = ea.expert_alone(header, arrays, x)
    assert r["frames"] == 50 and r["knot_weight_max_off"] < 1e-6
    knots = torch.as_tensor(grid_knots((3, 3), (False, False)), dtype=torch.float32)
    b_last = arrays["model.layers.2.bias"]
    for e in range(9):
        with torch.no_grad():
            y = model(torch.from_numpy(xn), knots[e].expand(50, 2)).numpy()
        w0 = (xn.astype(np.float64) @ arrays["model.layers.0.weight"][e].astype(np.float64))
        assert r["rms_wh"][0][e] == pytest.approx(float(np.sqrt(np.mean(w0 ** 2))), rel=1e-4)
        for i in (0, 1):
            b = arrays[f"model.layers.{i}.bias"][e].astype(np.float64)
            assert r["rms_b"][i][e] == pytest.approx(float(np.sqrt(np.mean(b ** 2))), rel=1e-6)
        wh = y - b_last[e]     # the output layer's weight part alone
        assert r["rms_wh"][2][e] == pytest.approx(float(np.sqrt(np.mean(wh.astype(np.float64) ** 2))), rel=1e-4)
        assert r["rms_b"][2][e] == pytest.approx(float(np.sqrt(np.mean(b_last[e].astype(np.float64) ** 2))), rel=1e-6)
    # every expert differs, so the per-expert numbers must too (a loop over one expert would not)
    assert len({round(v, 6) for v in r["rms_wh"][2]}) == 9


def test_rejects_a_model_without_a_grid(ea, tmp_path):
    from gfnn import MLP

    save_model(tmp_path / "mlp", MLP(3, 2, (4,)))
    header, arrays = read_model_file(tmp_path / "mlp.json")
    with pytest.raises(ValueError, match="needs a GFNN"):
        ea.expert_alone(header, arrays, np.zeros((2, 3), np.float32))


def test_page_only_builds_figure_and_page_from_the_json(ea, page_only_roundtrip):
    text, res = page_only_roundtrip(ea)
    assert "](expert_alone.png)" in text.split("## ", 1)[0]   # linked above the first run's section
    for label in res["runs"]:
        assert f"## {label}" in text


def test_runs_or_page_only_required(ea, page_only_copy, tmp_path, capsys):
    page_only_copy(ea)
    with pytest.raises(SystemExit) as e:
        ea.main([])
    assert e.value.code == 2 and "at least one RUN_DIR" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        ea.main(["--page-only", str(tmp_path)])
    assert e.value.code == 2 and "reads no run folders" in capsys.readouterr().err
    assert not (tmp_path / "expert_alone.md").exists()


def test_no_figure_without_a_2d_grid(ea, tmp_path):
    res = {"every": 20, "runs": {"x/one_axis/seed0": {"grid_sizes": [4], "rms_wh": [[1.0] * 4], "rms_b": [[1.0] * 4]}}}
    assert ea.figure(res, tmp_path / "f.png") is None and not (tmp_path / "f.png").exists()
    text = ea.page(res)
    assert "(not a 2-D grid: see the JSON)" in text and "expert_alone.png" not in text


def test_page_names_each_runs_every_when_they_differ(ea):
    """The intro names one --every only when every run used it; otherwise each run's section
    says its own (the JSON's top-level value is the last invocation's)."""
    res = json.loads(ea.JSON.read_text())
    assert all(r["every"] == 20 for r in res["runs"].values())
    assert "\n20-th) with the grid coordinate" in ea.page(res) and "(every 20-th)" not in ea.page(res)
    first = sorted(res["runs"])[0]
    res["runs"][first]["every"] = 5
    text = ea.page(res)
    assert "\nk-th, given per run)" in text and "(every 5-th)" in text and text.count("(every 20-th)") == 2
