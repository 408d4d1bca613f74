"""Fixture ``bench_script``: a script of ``benchmarks/`` loaded as a module (the scripts import
their sibling ``_common``, so ``benchmarks/`` is on sys.path while one loads)."""

from __future__ import annotations

import importlib.util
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
