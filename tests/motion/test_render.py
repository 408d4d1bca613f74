"""Foot contacts on constructed motion, footfall plot and GIF rendering, CLI commands."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from gfnn.motion import Motion, Skeleton, save_bvh
from gfnn.motion.render import box_smooth, foot_contacts, plot_contacts, render_clip

from .conftest import random_motion


def stepping_clip(fps: float = 24.0, seconds: float = 4.0) -> tuple[Motion, np.ndarray]:
    """Root moving at 50 cm/s along +z; two feet alternating: planted (fixed in the world,
    on the ground) for 0.5 s then swinging (lifted, moving at 100 cm/s) for 0.5 s."""
    T = int(seconds * fps)
    t = np.arange(T) / fps
    sk = Skeleton(["Hips", "LeftFoot", "RightFoot"], np.array([-1, 0, 0]),
                  np.array([[0, 0, 0], [5.0, -40, 0], [-5.0, -40, 0]]))
    root = np.stack([np.zeros(T), np.full(T, 40.0), 50.0 * t], -1)
    pos = np.broadcast_to(sk.offsets, (T, 3, 3)).copy()
    pos[:, 0] = root
    truth = np.zeros((T, 2), bool)
    for f, phase in ((0, 0.0), (1, 0.5)):
        ph = ((t / 1.0) + phase) % 1.0
        stance = ph < 0.5
        truth[:, f] = stance
        # world foot z: piecewise, planted in stance, catching up in swing
        cycles = np.floor(t + phase)
        z_plant = 50.0 * (cycles + 0.25) - 50.0 * phase  # any constant per cycle
        z_swing = z_plant + 100.0 * (ph - 0.5)
        z = np.where(stance, z_plant, z_swing)
        y = np.where(stance, 0.0, 8.0 * np.sin(np.pi * (ph - 0.5) / 0.5))
        pos[:, f + 1] = np.stack([np.full(T, pos[0, f + 1, 0]), y - 40.0, z - root[:, 2]], -1)
    rot = np.zeros((T, 3, 4))
    rot[..., 3] = 1
    return Motion(sk, fps, rot, pos, "steps"), truth


def test_foot_contacts_recover_constructed_stance():
    m, truth = stepping_clip()
    c = foot_contacts(m, ["LeftFoot", "RightFoot"], ground=0.0)
    assert c.shape == truth.shape
    agree = (c == truth).mean()
    assert agree > 0.9, agree
    # alternating: never both in swing for long, and the two feet differ most of the time
    assert (c[:, 0] != c[:, 1]).mean() > 0.8


def test_foot_contacts_speed_threshold_matters():
    m, _ = stepping_clip()
    # a foot hovering just above ground but sliding fast is not a contact
    m.positions[:, 1, 1] = -40.0 + 1.0
    m.positions[:, 1, 2] = np.linspace(0, 500, m.num_frames)
    c = foot_contacts(m, [1, 2], ground=0.0, speed_fraction=0.0)
    assert not c[:, 0].any()
    # metres: thresholds scale with units_per_cm
    m2, truth = stepping_clip()
    m2.positions *= 0.01
    c2 = foot_contacts(m2, [1, 2], ground=0.0, units_per_cm=0.01)
    assert (c2 == truth).mean() > 0.9


def test_gap_filling_and_pruning():
    from gfnn.motion.render import _fill_and_prune
    c = np.array([1, 1, 0, 0, 1, 1, 0, 0, 0, 1, 0, 1, 1, 1], bool)[:, None]
    out = _fill_and_prune(c, fill_gaps=2, min_frames=2)[:, 0].astype(int).tolist()
    assert out == [1, 1, 1, 1, 1, 1, 0, 0, 0, 1, 1, 1, 1, 1]
    c = np.array([0, 1, 0, 0, 0, 1, 1, 0], bool)[:, None]
    out = _fill_and_prune(c, fill_gaps=2, min_frames=2)[:, 0].astype(int).tolist()
    assert out == [0, 0, 0, 0, 0, 1, 1, 0]


def test_box_smooth():
    x = np.array([0, 0, 3.0, 0, 0])
    np.testing.assert_allclose(box_smooth(x, 3), [0, 1, 1, 1, 0])
    np.testing.assert_allclose(box_smooth(np.ones((7, 2)), 5), np.ones((7, 2)))


def test_plot_and_gif(tmp_path):
    from PIL import Image
    m, truth = stepping_clip(seconds=1.0)
    png = plot_contacts(truth, m.fps, ["L", "R"], out=tmp_path / "c.png")
    assert (tmp_path / "c.png").stat().st_size > 1000 and png is not None
    gif = render_clip(m, tmp_path / "a.gif", fps=12, size=2, dpi=40, contacts=truth,
                      feet=[1, 2])
    im = Image.open(gif)
    assert im.n_frames == 12 and im.size == (80, 80)
    with pytest.raises(ValueError, match="gif"):
        render_clip(m, tmp_path / "a.avi")


def test_cli_render_and_contacts(tmp_path):
    from gfnn.motion.cli import app, guess_feet
    m = random_motion(T=12, seed=0)
    p = save_bvh(m, tmp_path / "x.bvh")
    r = CliRunner(env={"COLUMNS": "200"}).invoke(app, ["contacts", str(p), "--out", str(tmp_path / "c.png"),
                                 "--feet", "LeftFoot,RightFoot"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "c.png").exists() and "contact fraction" in r.output
    r = CliRunner(env={"COLUMNS": "200"}).invoke(app, ["render", str(p), "--out", str(tmp_path / "x.gif"),
                                 "--size", "2", "--dpi", "30"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "x.gif").exists()
    r = CliRunner(env={"COLUMNS": "200"}).invoke(app, ["contacts", str(p), "--out", str(tmp_path / "d.png"),
                                 "--feet", "Nope"])
    assert r.exit_code == 2 and "Nope" in r.output, r.output     # a usage error naming the joint, not a traceback
    assert isinstance(r.exception, SystemExit) and not (tmp_path / "d.png").exists()
    assert guess_feet(["Hips", "Foot_L", "Toes_L", "Foot_R", "Toes_R"]) == ["Toes_L", "Toes_R"]
    assert guess_feet(["Hips", "LeftFoot", "RightFoot"]) == ["LeftFoot", "RightFoot"]


def test_cli_convert_dog_without_data(tmp_path):
    from gfnn.motion.cli import app
    r = CliRunner(env={"COLUMNS": "200"}).invoke(app, ["convert-dog", "--out", str(tmp_path / "o"),
                                 "--data", str(tmp_path / "nothing" / "dog")])
    assert r.exit_code == 2 and "no such folder" in r.output and not (tmp_path / "o").exists()
    r = CliRunner(env={"COLUMNS": "200"}).invoke(app, ["convert-dog", "--out", str(tmp_path / "o"),
                                 "--test-fraction", "1.5"])
    assert r.exit_code == 2 and "--test-fraction" in r.output and not (tmp_path / "o").exists()


@pytest.mark.parametrize("args,needle", [
    (["contacts", "{x}", "--start", "100"], "past the end"),
    (["contacts", "{x}", "--seconds", "-1"], "--seconds > 0"),
    (["contacts", "{x}", "--units-per-cm", "0"], "must be > 0"),
    (["render", "{x}", "--start", "100"], "past the end"),
    (["render", "{x}", "--fps", "0"], "--fps"),
    (["render", "{dir}"], "is a folder"),
    (["contacts", "{dir}"], "is a folder"),
])
def test_cli_bad_windows_and_inputs_are_usage_errors(tmp_path, args, needle):
    """An empty time window, a zero rate or scale, a folder named like a clip: exit 2 and a
    message, not a traceback, a NaN contact fraction or an empty plot."""
    from gfnn.motion.cli import app

    x = save_bvh(random_motion(T=12, seed=0), tmp_path / "x.bvh")
    (tmp_path / "d.bvh").mkdir()
    args = [a.format(x=x, dir=tmp_path / "d.bvh") for a in args]
    out = tmp_path / ("o.gif" if args[0] == "render" else "o.png")
    r = CliRunner(env={"COLUMNS": "200"}).invoke(app, [*args, "--out", str(out)])
    assert r.exit_code == 2 and needle in " ".join(r.output.split()), r.output
    assert not out.exists()
    assert r.exception is None or isinstance(r.exception, SystemExit)


def test_render_cli_rejects_bad_output_cleanly(tmp_path):
    from typer.testing import CliRunner

    from gfnn.motion.cli import app

    r = CliRunner(env={"COLUMNS": "200"}).invoke(app, ["render", str(tmp_path / "missing.bvh"), "--out", str(tmp_path / "x.xyz")])
    assert r.exit_code == 2 and "must end in .gif or .mp4" in r.output
