"""benchmarks/gesture_arch.py: the paired comparison of the gesture architectures (amendment of
2026-12-21 06:04 in docs/results/gesture_protocol.md)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gfnn.gesture.evaluate import evaluate
from gfnn.gesture.model import GestureNetConfig
from gfnn.gesture.procedural import generate_dataset
from gfnn.gesture.runtime import load_gesture_model
from gfnn.gesture.train import GestureTrainConfig, train_gesture


@pytest.fixture(scope="module")
def ga(bench_script):
    return bench_script("gesture_arch")


def test_verdict_rule_and_the_four_predictions(ga):
    assert ga.verdict([0.01, 0.05], +1) == "thesis holds" and ga.verdict([-0.05, -0.01], +1) == "reversed"
    assert ga.verdict([-0.01, 0.05], +1) == "no difference shown" and ga.verdict(None, +1) == "undefined"
    assert ga.verdict([-0.05, -0.01], -1) == "thesis holds" and ga.verdict([0.01, 0.05], -1) == "reversed"
    # exactly the amendment's predictions (docs/results/gesture_protocol.md, 2026-12-21 06:04)
    assert ga.PREDICTIONS == {("frame", "strike_recall"): +1, ("frame", "progress_mae_mid"): -1,
                              ("window", "strike_recall"): +1, ("window", "min_val_loss"): -1}
    assert ga.welch([1.0], [0.0, 1.0]) is None
    lo, hi = ga.welch([1.0, 1.1, 0.9], [0.0, 0.1, -0.1])
    # difference 1, each sd 0.1 over 3 seeds: se 0.0816, Welch df 4, t 2.776 -> 1 +- 0.2267
    assert [lo, hi] == pytest.approx([0.7733, 1.2267], abs=1e-3)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A dilated and a frame run, each 2 tiny seeds, evaluated on 2 short test takes."""
    root = tmp_path_factory.mktemp("arch_runs")
    train, test, idle = generate_dataset(3, 2, 8.0), generate_dataset(4, 3, 8.0), generate_dataset(5, 1, 6.0, idle_only=True)
    dirs = {}
    for arch in ("dilated", "frame"):
        dirs[arch] = root / arch
        for seed in (0, 1):
            out = dirs[arch] / f"seed{seed}"
            _, _, path = train_gesture(train, generate_dataset(6, 1, 6.0), GestureNetConfig(hidden=(6, 6), arch=arch),
                                       GestureTrainConfig(epochs=2, seed=seed, sequence_frames=400, progress=False,
                                                          val_every_epochs=1), out_dir=out)
            ev = evaluate(load_gesture_model(path), test, idle, bootstrap=10)
            ev.update(epochs=2, seed=seed, arch=arch)
            (out / "eval.json").write_text(json.dumps(ev, default=float))
    dirs["window"] = root / "window"            # no run yet: reported as missing
    return dirs, test


def test_paired_bootstrap_of_identical_models_is_exactly_zero(ga, runs):
    dirs, test = runs
    m = load_gesture_model(dirs["frame"] / "seed0" / "model.json")
    st = ga.take_stats_of(m, test)
    boot = ga.paired_bootstrap({"dilated": [st], "frame": [st]}, resamples=50)
    for k in ga.METRICS:
        assert np.array_equal(boot["dilated"][k], boot["frame"][k], equal_nan=True)   # the same players
    assert np.nanstd(boot["frame"]["progress_mae_mid"]) > 0                           # ... resampled


def test_compare_and_page(ga, runs):
    dirs, test = runs
    res = ga.compare(resamples=40, rounds=2, frames=60, runs_dirs=dirs, test=test, epochs=2, seeds=(0, 1))
    assert set(res["architectures"]) == {"dilated", "frame"} and set(res["comparisons"]) == {"frame"}
    c = res["comparisons"]["frame"]
    assert c["seeds"] == [0, 1] and c["complete"]
    assert c["strike_recall"]["predicted"] == "dilated higher" and c["progress_mae_mid"]["predicted"] == "dilated lower"
    for m in ("frame_accuracy", "none_precision", "min_val_loss"):     # not predicted for frame: no verdict
        assert c[m]["verdict"] is None and c[m]["predicted"] is None
    r = c["progress_mae_mid"]
    assert r["verdict"] == ga.verdict(r["bootstrap_ci95"], -1)
    per = res["architectures"]["frame"]["metrics"]["progress_mae_mid"]["per_seed"]
    assert r["frame"] == pytest.approx(np.mean(list(per.values())))   # the seed mean on all players
    per_d = res["architectures"]["dilated"]["metrics"]["progress_mae_mid"]["per_seed"]
    assert r["dilated"] == pytest.approx(np.mean(list(per_d.values())))
    assert r["difference"] == pytest.approx(r["dilated"] - r["frame"])          # dilated minus baseline
    assert np.mean(r["t_ci95"]) == pytest.approx(r["difference"])              # the t interval around it
    assert r["bootstrap_ci95"][0] <= r["bootstrap_ci95"][1]
    comp = res["compute"]
    assert comp["frame"]["taps"] == [1, 1, 1] and comp["dilated"]["dilations"] == [1, 4, 16]
    assert comp["frame"]["multiply_adds"] < comp["dilated"]["multiply_adds"]
    json.dumps(res, allow_nan=False)                                    # strict JSON
    res["meta"]["command"] = "python benchmarks/gesture_arch.py"
    text = ga.page(res)
    assert "not yet: `window`" in text and "| frame | 1x1, 1x1, 1x1 | 1 |" in text and "descriptive" in text
    assert "provisional" not in text.split("## Per architecture")[0].split("### `frame`")[1]
    # the figures each architecture's gesture.py run drew are linked (only those that exist)
    fig = ga.PAGE.parent / ga.FIG_DIRS["frame"] / "progress.png"
    assert ("![frame progress](gesture_arch/frame/progress.png)" in text) == fig.is_file()
    assert "![window" not in text                                         # not in this res
    # one registered seed missing on the baseline's side: verdicts marked provisional
    res3 = ga.compare(resamples=20, rounds=1, frames=20, runs_dirs=dirs, test=test, epochs=2, seeds=(0, 1, 2))
    assert not res3["comparisons"]["frame"]["complete"]
    res3["meta"]["command"] = "x"
    assert "(provisional)" in ga.page(res3)


def test_seeds_outside_the_registered_set_are_left_out(ga, runs):
    dirs, test = runs
    res = ga.compare(resamples=10, rounds=1, frames=20, runs_dirs=dirs, test=test, epochs=2, seeds=(1,))
    assert res["architectures"]["dilated"]["seeds"] == [1] and res["comparisons"]["frame"]["seeds"] == [1]


def test_a_changed_evaluation_is_refused(ga, runs, tmp_path):
    import shutil

    dirs, test = runs
    bad = {a: tmp_path / a for a in dirs}
    for a in ("dilated", "frame"):
        shutil.copytree(dirs[a], bad[a])
    ev = json.loads((bad["frame"] / "seed1" / "eval.json").read_text())
    ev["progress_mae_mid"] += 0.01
    (bad["frame"] / "seed1" / "eval.json").write_text(json.dumps(ev))
    with pytest.raises(SystemExit, match="frame seed 1"):
        ga.compare(resamples=5, rounds=1, frames=10, runs_dirs=bad, test=test, epochs=2, seeds=(0, 1))
