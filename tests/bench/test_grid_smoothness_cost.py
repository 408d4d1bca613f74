"""benchmarks/grid_smoothness_cost.py: the figure and page rebuilt from the committed JSON (nothing trained)."""

from __future__ import annotations


import pytest


@pytest.fixture(scope="module")
def gs(bench_script):
    return bench_script("grid_smoothness_cost")


def test_page_only_builds_figure_and_page_from_the_json(gs, page_only_roundtrip):
    text, res = page_only_roundtrip(gs)
    for k, v in res["ms_per_step"].items():
        assert ", ".join(f"{x:.1f}" for x in v) in text
    assert f"**{res['slowdown']['ratio']:.2f}**" in text


def test_made_by_names_the_script_from_the_root(gs):
    """The first run recorded the bare script name (run in benchmarks/); the page names it from the root."""
    assert gs._root_command("python grid_smoothness_cost.py --rounds 4") == \
        "python benchmarks/grid_smoothness_cost.py --rounds 4"
    assert gs._root_command("python benchmarks/grid_smoothness_cost.py") == "python benchmarks/grid_smoothness_cost.py"
