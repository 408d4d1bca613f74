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
