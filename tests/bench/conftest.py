"""Fixture ``bench_script``: a script of ``benchmarks/`` loaded as a module (the scripts import
their sibling ``_common``, so ``benchmarks/`` is on sys.path while one loads); ``page_only_copy``
and ``page_only_roundtrip`` for the scripts' ``--page-only`` mode."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"


def load_bench_script(name: str):
    """``benchmarks/<name>.py`` as a fresh module, with ``benchmarks/`` on sys.path while it loads."""
    sys.path.insert(0, str(BENCH))
    try:
        spec = importlib.util.spec_from_file_location(f"{name}_bench", BENCH / f"{name}.py")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
    finally:
        sys.path.remove(str(BENCH))
    return mod


@pytest.fixture(scope="session")
def bench_script():
    """``bench_script("multiseed")`` -> the module of ``benchmarks/multiseed.py``."""
    return load_bench_script


@pytest.fixture
def page_only_copy(monkeypatch, tmp_path):
    """``page_only_copy(mod)``: the script module's ``JSON``, ``PAGE`` and ``FIGURE`` moved into
    ``tmp_path``, the JSON a copy of the committed one (whose bytes it returns), so a
    ``--page-only`` test never rewrites the committed files."""
    def move(mod) -> bytes:
        src = mod.JSON.read_bytes()
        for name in ("JSON", "PAGE", "FIGURE"):
            monkeypatch.setattr(mod, name, tmp_path / getattr(mod, name).name)
        mod.JSON.write_bytes(src)
        return src
    return move


PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def page_only_roundtrip(page_only_copy):
    """``page_only_roundtrip(mod)`` -> ``(page text, results)``: ``mod.main(["--page-only"])`` on
    a copy of the committed JSON (:func:`page_only_copy`), checking what every ``--page-only``
    script promises: a PNG figure under 150 kB, linked from the page; the JSON read, never
    rewritten; and the page equal to the committed one (the committed page is what the
    committed JSON makes, so a page edited by hand, or a JSON changed without its page, fails)."""
    def run(mod):
        committed = mod.PAGE.read_text()
        src = page_only_copy(mod)
        assert mod.main(["--page-only"]) in (None, 0)
        assert mod.FIGURE.read_bytes()[:8] == PNG and mod.FIGURE.stat().st_size < 150_000
        text = mod.PAGE.read_text()
        assert f"]({mod.FIGURE.name})" in text
        assert mod.JSON.read_bytes() == src
        assert text == committed
        return text, json.loads(src)
    return run
