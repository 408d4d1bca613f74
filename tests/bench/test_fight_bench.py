"""benchmarks/fight.py: the figure and page rebuilt from the committed JSON (no fights run)."""

import json

import pytest


@pytest.fixture(scope="module")
def fb(bench_script):
    return bench_script("fight")


def test_figure_and_page_from_the_committed_json(fb, tmp_path):
    res = json.loads(fb.JSON.read_text())
    out = fb.figure(res, tmp_path / "fight.png")
    assert out.is_file() and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = fb.page(res)
    # every condition x bot row of the JSON is on the page, and the figure is linked when it exists
    for c, bots in res["conditions"].items():
        for bot in bots:
            assert f"| {c} | {bot} | " in text
    assert ("![blocks, hits and attacks by condition and bot](fight.png)" in text) == fb.FIGURE.is_file()


def test_page_only_mode_writes_figure_and_page_and_leaves_the_json(fb, page_only_roundtrip, capsys):
    page_only_roundtrip(fb)
    assert "from " in capsys.readouterr().out
    fb.JSON.unlink()
    with pytest.raises(SystemExit, match="no results to rebuild from"):
        fb.main(["--page-only"])
