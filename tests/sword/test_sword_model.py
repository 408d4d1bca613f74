"""Sword animation features, training, the autoregressive loop and its evaluation (thesis §5.6)."""

import numpy as np
import pytest

from sword_toy import toy_take
from gfnn.motion import quat as Q
from gfnn.sword.features import (SwordSpec, gamma_box, gamma_columns, input_layout, output_layout, sword_gamma,
                                 take_examples)
from gfnn.sword.geometry import closest_points
from gfnn.sword.take import SwordTake, SwordTakeError, load_npz, save_npz, to_motion
from gfnn.sword.train import SwordTrainConfig, build_model, mann_gating_features, parameter_count, train_sword


def test_layouts_have_the_thesis_sizes():
    assert input_layout().size == 197 and output_layout().size == 300
    lay = input_layout()
    assert [b.name for b in lay.blocks][:4] == ["own_tip", "own_dir", "player_tip", "player_dir"]
    assert gamma_columns() == list(range(lay.offset("player_tip") + 6, lay.offset("player_tip") + 9))
    lo, hi = gamma_box()
    assert np.allclose(np.subtract(hi, lo), (120, 200, 70))


def test_parameter_counts():
    assert parameter_count(SwordTrainConfig(model="gfnn")) == 32 * 30_770 == 984_640
    assert parameter_count(SwordTrainConfig(model="mlp")) == 985_602
    assert parameter_count(SwordTrainConfig(model="mann")) == 984_640 + 18 * 32 + 32 + 32 * 32 + 32 + 32 * 32 + 32
    assert len(mann_gating_features()) == 18


def test_examples_match_the_take(toy_takes):
    tk = toy_takes[0]
    spec = SwordSpec()
    x, y, t = take_examples(tk, spec)
    lay, out = input_layout(spec), output_layout(spec)
    assert x.shape == (tk.num_frames - 7, 197) and y.shape == (len(t), 300)
    k = 20
    f = t[k]
    S = spec.step
    own = lay.block(x, "own_tip")[k].reshape(3, 3)
    assert np.allclose(own, tk.tip[[f - 2 * S, f - S, f]], atol=1e-3)
    q = lay.block(x, "player_dir")[k].reshape(3, 3)
    d = tk.player_hilt[[f - 2 * S, f - S, f]] - tk.player_tip[[f - 2 * S, f - S, f]]
    assert np.allclose(q, d / np.linalg.norm(d, axis=1, keepdims=True), atol=1e-5)
    c1, c2, dist = closest_points(tk.hilt[f], tk.tip[f], tk.player_hilt[f], tk.player_tip[f])
    assert np.allclose(lay.block(x, "closest")[k], np.r_[c1, c2], atol=1e-3)
    assert np.isclose(lay.block(x, "distance")[k, 0], dist, atol=1e-3)
    assert np.allclose(lay.block(x, "joint_vel")[k], (tk.positions[f] - tk.positions[f - 1]).ravel(), atol=1e-3)
    assert np.allclose(out.block(y, "joint_pos")[k], tk.positions[f + 1].ravel(), atol=1e-3)
    r6 = out.block(y, "joint_rot")[k].reshape(-1, 6)
    assert np.allclose(np.abs(np.sum(Q.q_from_6d(r6) * tk.rotations[f + 1], -1)), 1, atol=1e-4)
    # gamma: the player's tip at t, normalised in the box and clamped
    g = sword_gamma(spec).numpy(x, x)
    lo, hi = gamma_box(spec)
    want = np.clip((tk.player_tip[t] - lo) / (np.subtract(hi, lo)), 0, 1)
    assert np.allclose(g, want, atol=1e-5)


def test_untracked_player_frames_drop_their_examples(toy_takes):
    tk = toy_takes[1]
    ph = tk.player_hilt.copy()
    ph[50:53] = np.nan
    bad = SwordTake(tk.skeleton, tk.positions, tk.rotations, ph, tk.player_tip, None, [], "defence", 30.0, "gaps")
    x, _, t = take_examples(bad)
    assert np.isfinite(x).all()
    S = 3
    for f in range(50, 53):
        for lag in (0, S, 2 * S):
            assert f + lag not in t


def test_take_validation_and_npz_round_trip(tmp_path, toy_takes):
    tk = toy_takes[0]
    p = save_npz(tk, tmp_path / "a.npz")
    back = load_npz(p)
    assert np.allclose(back.positions, tk.positions) and back.strikes == tk.strikes
    assert back.skeleton.names == tk.skeleton.names
    with pytest.raises(SwordTakeError, match="positions"):
        SwordTake(tk.skeleton, tk.positions[:, :3], tk.rotations, tk.player_hilt, tk.player_tip)
    with pytest.raises(SwordTakeError, match="strike 0"):
        SwordTake(tk.skeleton, tk.positions, tk.rotations, tk.player_hilt, tk.player_tip,
                  strikes=[{"label": 0, "windup": 5, "cut": 3, "end": 9}])
    with pytest.raises(SwordTakeError, match="fps 0 is outside"):   # the loader's own error class
        SwordTake(tk.skeleton, tk.positions, tk.rotations, tk.player_hilt, tk.player_tip, fps=0)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(SwordTakeError, match="bad.npz"):
        load_npz(bad)
    # the BVH view keeps the skeleton's bone lengths and the take's global pose
    m = to_motion(tk)
    assert np.allclose(m.global_positions(), tk.positions, atol=1e-6)


def test_malformed_take_files_name_the_file_and_field(tmp_path, toy_takes):
    """Truncated archives and fields of the wrong kind raise SwordTakeError naming the file and
    the field, never a raw numpy/zipfile error or a take built from garbage (strings read
    as True player_valid flags)."""
    p = save_npz(toy_takes[0], tmp_path / "a.npz")
    raw = p.read_bytes()
    for name, data in (("cut", raw[: len(raw) // 2]), ("empty", b"")):
        (tmp_path / f"{name}.npz").write_bytes(data)
        with pytest.raises(SwordTakeError, match=rf"{name}\.npz: not a readable sword take \(\.npz\)"):
            load_npz(tmp_path / f"{name}.npz")
    with np.load(p) as z:
        d = {k: z[k] for k in z.files}
    cases = {
        "fps": (np.array([30.0, 30.0]), "field 'fps' must be one number"),
        "strikes": (np.full((1, 5), np.nan), "field 'strikes' must be integers"),
        "positions": (np.full(d["positions"].shape, "a"), "field 'positions' must hold numbers"),
        "player_valid": (np.full(d["player_valid"].shape, "no"), "field 'player_valid' must be booleans"),
        "meta": (np.array("[1, 2]"), "field 'meta' must be a JSON object"),
    }
    for k, (v, match) in cases.items():
        f = tmp_path / f"bad_{k}.npz"
        np.savez(f, **{**d, k: v})
        with pytest.raises(SwordTakeError, match=rf"bad_{k}\.npz: {match}"):
            load_npz(f)


@pytest.fixture(scope="module")
def trained(tmp_path_factory, toy_takes):
    out = tmp_path_factory.mktemp("sword_run")
    cfg = SwordTrainConfig(model="gfnn", hidden=(16, 16), grid=(2, 2, 2), steps=300, batch_size=16, lr=3e-3,
                           l2=0.0, dropout=0.0, log_every=100, val_every=100, checkpoint_every=100, progress=False)
    run = train_sword(cfg, toy_takes[:3], out, toy_takes[3:])
    return out, run


def test_training_reduces_the_loss_and_saves_a_runtime_model(trained):
    from gfnn.runtime import load_runtime

    out, run = trained
    assert (out / "model.json").exists() and (out / "run.json").exists()
    import csv
    rows = list(csv.DictReader(open(out / "train_log.csv")))
    first, last = float(rows[0]["loss"]), float(rows[-1]["loss"])
    assert last < 0.7 * first
    rt = load_runtime(out / "model.json")
    x, _, _ = take_examples(toy_take(7))
    yt = run["predictor"].predict(x[:5])
    assert np.allclose(rt.predict(x[:5]), np.asarray(yt), atol=2e-4)


def test_resume_is_bit_identical(tmp_path, toy_takes):
    cfg = SwordTrainConfig(model="mann", hidden=(8, 8), grid=(2, 2, 2), steps=40, batch_size=8, log_every=10,
                           val_every=0, checkpoint_every=20, progress=False)
    a = train_sword(cfg, toy_takes[:2], tmp_path / "a")
    half = SwordTrainConfig(**{**cfg.to_dict(), "steps": 20, "hidden": (8, 8), "mlp_hidden": (774, 774),
                               "grid": (2, 2, 2), "gating_hidden": (32, 32)})
    train_sword(half, toy_takes[:2], tmp_path / "b")
    b = train_sword(cfg, toy_takes[:2], tmp_path / "b", resume=True)
    for (n, p), (_, q) in zip(a["predictor"].state_dict().items(), b["predictor"].state_dict().items()):
        assert np.array_equal(p.numpy(), q.numpy()), n


def test_rollout_streaming_equals_batch_and_survives_bad_input(trained, toy_takes):
    from gfnn.runtime import load_runtime
    from gfnn.sword.runtime import SwordAnimator, rollout

    out, _ = trained
    rt = load_runtime(out / "model.json")
    takes = [toy_take(11, 80), toy_take(12, 80)]
    res = rollout(rt, takes)
    assert res.positions.shape == (2, 80, 25, 3) and np.isfinite(res.positions).all()
    assert np.allclose(res.positions[:, :7], np.stack([t.positions[:7] for t in takes]))
    tk = takes[1]
    # batch rows are independent: row 1 alone follows the batched row for the first frames
    # (float32 BLAS differs between batch shapes, and the loop amplifies it later)
    one = rollout(rt, [tk])
    assert np.allclose(one.positions[0, :20], res.positions[1, :20], atol=1e-3)
    an = SwordAnimator(rt, tk.skeleton.names, tk.positions[:7])
    # stream: observe the first 6 player samples (the rollout's history), then step
    for f in range(6):
        an.observe(tk.player_hilt[f], tk.player_tip[f])
    for f in range(6, 79):
        p, r = an.step(tk.player_hilt[f], tk.player_tip[f])
        assert np.allclose(p, one.positions[0, f + 1], atol=1e-5)
    # NaN, infinite and absurd player samples are held; the pose stays finite
    an2 = SwordAnimator(rt, tk.skeleton.names, tk.positions[:7])
    for f in range(40):
        h, s = tk.player_hilt[f].copy(), tk.player_tip[f].copy()
        if f % 5 == 1:
            h[:] = np.nan
        if f % 7 == 2:
            s[0] = np.inf
        if f % 11 == 3:
            s[1] = 1e9
        p, r = an2.step(h, s)
        assert np.isfinite(p).all() and np.isfinite(r).all()
    assert an2.held_inputs > 0
    # a dropped sample (None) or one of another size is held like NaN (both crashed in a reshape)
    held = an2.held_inputs
    for h, s in ((None, tk.player_tip[40]), (tk.player_hilt[41], np.zeros(2)), ("x", None)):
        p, r = an2.step(h, s)
        assert np.isfinite(p).all() and np.isfinite(r).all()
    assert an2.held_inputs == held + 3
    # a non-finite shown pose counts as the last one again: the character's window moves with
    # the player's (it stood still while the player's moved on, so the two drifted apart)
    before = an2._loop.pos.copy()
    an2.observe(tk.player_hilt[42], tk.player_tip[42], (np.full_like(tk.positions[0], np.nan), tk.rotations[0]))
    after = an2._loop.pos
    assert np.array_equal(after[:, :-1], before[:, 1:]) and np.array_equal(after[:, -1], before[:, -1])


def test_the_loop_rejects_a_diverging_prediction(toy_takes):
    from gfnn.sword.runtime import SwordAnimator

    class Exploding:
        def predict(self, x):
            y = np.zeros((x.shape[0], 300), np.float32)
            y[:, 0] = np.nan
            return y

    tk = toy_takes[0]
    an = SwordAnimator(Exploding(), tk.skeleton.names, tk.positions[:7])
    p, r = an.step(tk.player_hilt[7], tk.player_tip[7])
    assert np.allclose(p, tk.positions[6]) and an.rejected == 1


def test_evaluation_of_the_recorded_motion_itself(toy_takes):
    from gfnn.sword.evaluate import evaluate_rollouts

    class Oracle:
        """Predicts the recorded next pose from the frame index hidden in the joint positions."""

        def __init__(self, take):
            self.take = take

        def predict(self, x):
            lay = input_layout()
            p = lay.block(x, "joint_pos").reshape(-1, 25, 3).astype(np.float64)
            d = np.abs(self.take.positions[None] - p[:, None]).max((2, 3))
            f = d.argmin(1)
            nxt = self.take.positions[np.minimum(f + 1, self.take.num_frames - 1)]
            vel = nxt - self.take.positions[f]
            rot = Q.q_to_6d(self.take.rotations[np.minimum(f + 1, self.take.num_frames - 1)])
            return np.concatenate([nxt.reshape(len(f), -1), vel.reshape(len(f), -1), rot.reshape(len(f), -1)], 1)

    tk = toy_takes[0]                      # one blocked strike and one miss in its recording
    res = evaluate_rollouts(Oracle(tk), [tk])
    assert res["pose_difference_mean"] < 1e-6 and res["one_step_mean"] < 1e-6
    assert res["threatening_strikes"] == 1 and res["outcomes"]["model"] == res["outcomes"]["recorded"]
    assert res["block_rate"] == res["block_rate_recorded"] == 1.0      # the recording replayed blocks as it did
    assert set(res["bones"]) == {"Sword tip", "Left wrist", "Right wrist", "Left elbow", "Right elbow"}


def test_the_animation_side_does_not_import_gesture_recognition():
    """STYLE: gesture and sword animation meet only in the interaction runtime. Only the data
    generator (procedural.py) borrows the gesture package's simulated VR player."""
    import ast
    from pathlib import Path

    import gfnn.sword as pkg

    folder = Path(pkg.__path__[0])
    for f in sorted(folder.glob("*.py")):
        if f.name == "procedural.py":
            continue
        tree = ast.parse(f.read_text())
        mods = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module} | \
            {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        assert not any(m.startswith("gfnn.gesture") for m in mods), f.name


def test_grid_smoothness_is_a_gfnn_option(tmp_path, toy_takes):
    import csv

    with pytest.raises(ValueError, match="gfnn"):
        SwordTrainConfig(model="mlp", grid_smoothness=1.0)
    cfg = SwordTrainConfig(model="gfnn", hidden=(8, 8), grid=(2, 2, 2), steps=20, batch_size=8, log_every=10,
                           val_every=0, checkpoint_every=0, progress=False, grid_smoothness=1e4)
    train_sword(cfg, toy_takes[:2], tmp_path / "s")
    rows = list(csv.DictReader(open(tmp_path / "s" / "train_log.csv")))
    assert float(rows[-1]["smooth"]) > 0


def test_sword_train_cli_refuses_to_replace_a_finished_run(tmp_path):
    """A second `gfnn sword train` into a finished run folder once started afresh over it."""
    from typer.testing import CliRunner

    from gfnn.cli import app

    (tmp_path / "model.json").write_text("{}")
    r = CliRunner().invoke(app, ["sword", "train", "--out", str(tmp_path), "--steps", "1"])
    assert r.exit_code == 2 and "already holds a trained model" in r.output and "--resume" in r.output
    assert (tmp_path / "model.json").read_text() == "{}" and sorted(p.name for p in tmp_path.iterdir()) == ["model.json"]


def test_sword_train_cli_names_a_missing_data_folder(tmp_path):
    from typer.testing import CliRunner

    from gfnn.cli import app

    r = CliRunner().invoke(app, ["sword", "train", "--out", str(tmp_path / "run"), "--data", str(tmp_path / "none"),
                                 "--steps", "1"])
    assert r.exit_code == 2 and "none: no such folder" in r.output


def test_a_take_at_another_rate_is_refused_by_training_and_rollout(toy_takes, tmp_path):
    """The models run at 30 fps: a 60 fps take used to train and roll out without a word."""
    import dataclasses

    from gfnn.sword.runtime import rollout

    fast = dataclasses.replace(toy_takes[0], fps=60.0)
    with pytest.raises(ValueError, match=r"take 'toy.*' is at 60 fps; the sword models run at 30 fps"):
        train_sword(SwordTrainConfig(hidden=(4,), grid=(2, 2, 2), steps=1, progress=False), [toy_takes[1], fast],
                    tmp_path / "r")
    with pytest.raises(ValueError, match="is at 60 fps"):
        rollout(None, [fast])


def test_the_animator_says_at_construction_what_cannot_drive_it(toy_takes):
    """A model file's runtime that is not a defence model is refused when the animator is
    built (it failed on every step instead); a scripted model without a header is not checked."""
    from gfnn.io.examples import example_predictor
    from gfnn.runtime import RuntimeModel
    from gfnn.sword.runtime import SwordAnimator

    tk = toy_takes[0]
    with pytest.raises(ValueError, match="not a defence model"):
        SwordAnimator(RuntimeModel.from_predictor(example_predictor("mlp")), tk.skeleton.names, tk.positions[:7])

    class Scripted:
        def predict(self, x):
            return np.zeros((x.shape[0], 300), np.float32)

    SwordAnimator(Scripted(), tk.skeleton.names, tk.positions[:7])
