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
