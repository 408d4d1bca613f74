"""benchmarks/grid_smoothness_cost.py: the figure and page rebuilt from the committed JSON (nothing trained)."""

from __future__ import annotations

import json

import pytest


@pytest.fixture(scope="module")
def gs(bench_script):
    return bench_script("grid_smoothness_cost")


def test_page_only_builds_figure_and_page_from_the_json(gs, page_only_copy, tmp_path):
    committed = gs.PAGE.read_text()
    src = page_only_copy(gs)
    gs.main(["--page-only"])
    png = tmp_path / "grid_smoothness_cost.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size < 150_000
    text = (tmp_path / "grid_smoothness_cost.md").read_text()
    assert "](grid_smoothness_cost.png)" in text
    res = json.loads(src)
    for k, v in res["ms_per_step"].items():
        assert ", ".join(f"{x:.1f}" for x in v) in text
    assert f"**{res['slowdown']['ratio']:.2f}**" in text
    assert gs.JSON.read_bytes() == src          # the JSON is read, never rewritten
    assert text == committed                    # the committed page is what the JSON makes


def test_made_by_names_the_script_from_the_root(gs):
    """The first run recorded the bare script name (run in benchmarks/); the page names it from the root."""
    assert gs._root_command("python grid_smoothness_cost.py --rounds 4") == \
        "python benchmarks/grid_smoothness_cost.py --rounds 4"
    assert gs._root_command("python benchmarks/grid_smoothness_cost.py") == "python benchmarks/grid_smoothness_cost.py"
