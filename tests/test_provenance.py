"""gfnn.provenance: the commit and CPU a results JSON records."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from gfnn.provenance import cpu_name, git_commit

ROOT = Path(__file__).resolve().parents[1]


def test_git_commit_in_and_outside_a_checkout(tmp_path):
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                              check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not run from a git checkout")
    assert git_commit(ROOT) == head and re.fullmatch(r"[0-9a-f]{40}", head)
    assert git_commit(ROOT / "src" / "gfnn") == head          # any folder inside the checkout
    assert git_commit(tmp_path) == "unknown"                  # no checkout: not an error, not ""
    assert git_commit(tmp_path / "missing") == "unknown"      # no such folder


def test_cpu_name_is_a_name():
    name = cpu_name()
    assert isinstance(name, str) and name.strip() == name and name
    if Path("/proc/cpuinfo").is_file() and "model name" in Path("/proc/cpuinfo").read_text():
        assert name != "x86_64"   # the model name, not platform.processor()'s architecture
