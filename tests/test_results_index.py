"""docs/results/README.md lists every results JSON and every results page, and links only pages
that exist (so a new benchmark cannot land without saying where its numbers are shown)."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
INDEX = ROOT / "docs" / "results" / "README.md"


def test_every_json_and_page_is_in_the_index():
    text = INDEX.read_text()
    jsons = sorted(p.name for p in (ROOT / "benchmarks" / "results").glob("*.json"))
    pages = sorted(p.name for p in (ROOT / "docs" / "results").glob("*.md") if p.name != "README.md")
    assert jsons and pages
    assert [j for j in jsons if f"`{j}`" not in text] == []
    assert [p for p in pages if f"]({p})" not in text] == []
    linked = re.findall(r"\]\(([^)]+\.md)\)", text)
    assert [p for p in linked if not (INDEX.parent / p).is_file()] == []
    named = re.findall(r"`([a-z0-9_]+\.json)`", text)
    assert [j for j in named if j not in jsons] == []
