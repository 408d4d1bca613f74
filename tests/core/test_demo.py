"""`gfnn demo` runs end to end (tiny step count) and writes its plot and summary."""

import json

from typer.testing import CliRunner

from gfnn.cli import app


def test_demo_smoke(tmp_path):
    r = CliRunner(env={"COLUMNS": "200"}).invoke(app, ["demo", "--out", str(tmp_path), "--steps", "300"])
    assert r.exit_code == 0, r.output
    s = json.loads((tmp_path / "demo_summary.json").read_text())
    assert [m["params"] for m in s["models"]] == [10501, 10375]
    assert all(m["mean"] > 0 for m in s["models"])
    assert (tmp_path / "demo_ackley_small.png").stat().st_size > 10_000


def test_demo_refuses_impossible_steps(tmp_path):
    """--steps -1 once trained nothing and still printed a GFNN-vs-MLP verdict."""
    r = CliRunner(env={"COLUMNS": "200"}).invoke(app, ["demo", "--out", str(tmp_path), "--steps", "-1"])
    assert r.exit_code == 2 and "--steps" in r.output
    assert not (tmp_path / "demo_summary.json").exists()


def test_cli_import_is_torch_free():
    """`gfnn --help` mounts every subcommand; none may pull in torch or matplotlib to do it."""
    import subprocess
    import sys

    code = ("import sys, gfnn.cli; bad = sorted(m for m in sys.modules if m.split('.')[0] in ('torch', 'matplotlib'));"
            "assert not bad, bad[:5]")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
