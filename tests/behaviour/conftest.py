"""Shared helpers for the behaviour tests (thesis §5.5)."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from gfnn.behaviour import load_machine


@pytest.fixture(scope="session")
def sword():
    return load_machine("sword_fighting")


@pytest.fixture(scope="session")
def greeting():
    return load_machine("greeting")


@pytest.fixture
def write_machine(tmp_path: Path):
    """write_machine(text, name="m.toml") -> Path of a dedented machine file."""

    def _w(text: str, name: str = "m.toml") -> Path:
        p = tmp_path / name
        p.write_text(textwrap.dedent(text), encoding="utf-8")
        return p

    return _w
