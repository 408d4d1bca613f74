"""The console entry point ``gfnn`` (``gfnn.cli.main``): an error the commands do not check for
ends in one line and exit code 1, not a traceback; ``GFNN_TRACEBACK=1`` keeps the traceback."""

from __future__ import annotations

import subprocess
import sys

import pytest


def _boom():
    raise KeyError("positions")


def test_an_unexpected_error_is_one_line_and_exit_1(monkeypatch, capsys):
    import gfnn.cli as cli

    monkeypatch.setattr(cli, "app", _boom)
    monkeypatch.delenv("GFNN_TRACEBACK", raising=False)
    with pytest.raises(SystemExit) as ei:
        cli.main()
    assert ei.value.code == 1
    err = capsys.readouterr().err
    assert err.startswith("gfnn: unexpected KeyError: 'positions'\n") and "GFNN_TRACEBACK=1" in err
    assert "Traceback" not in err and len(err.splitlines()) == 2
    monkeypatch.setenv("GFNN_TRACEBACK", "1")
    with pytest.raises(KeyError):
        cli.main()


def test_checked_errors_keep_their_exit_code_through_the_entry_point(tmp_path):
    """A usage error still exits 2 with its own message (typer's SystemExit passes through)."""
    r = subprocess.run([sys.executable, "-c", "from gfnn.cli import main; main()", "view", str(tmp_path / "none.bvh")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "none.bvh" in r.stderr and "unexpected" not in r.stderr, r.stderr


def test_malformed_inputs_found_by_fuzzing_are_usage_errors(tmp_path):
    """Inputs that ended in a traceback (helper fuzzing, 2026-12-21): exit 2 naming the input."""
    from typer.testing import CliRunner

    from gfnn.cli import app

    runner = CliRunner()
    zero = tmp_path / "zero.bvh"
    zero.write_text("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n"
                    " End Site\n {\n  OFFSET 0 1 0\n }\n}\nMOTION\nFrames: 0\nFrame Time: 0.04\n")
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "train_log.csv").write_bytes(b"\xffstep,loss\n1,2\n")
    cases = [
        (["locomotion", "path", "--out", str(tmp_path / "p.txt")], "--out"),
        (["locomotion", "render", str(zero), "--out", str(tmp_path / "r.gif")], "zero.bvh has no frames"),
        (["locomotion", "table41", f"a={tmp_path / 'missing.json'}", "--repeats", "1"], "cannot measure"),
        (["model", "curves", str(tmp_path / "run"), "--out", str(tmp_path / "c.png")], "not UTF-8"),
        (["gesture", "from-bvh", str(zero), str(tmp_path / "g.npz"), "--head", "Hips", "--left", "Hips",
          "--right", "Hips"], "a gesture take needs at least two"),
    ]
    for args, needle in cases:
        r = runner.invoke(app, args)
        said = " ".join(r.output.split())
        assert r.exit_code == 2 and needle in said, (args, r.output)
        assert r.exception is None or isinstance(r.exception, SystemExit), (args, r.exception)
