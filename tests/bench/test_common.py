"""benchmarks/_common.py: the "Made by" command a results page prints must paste and run at the
repository root as written."""

from __future__ import annotations

import shlex
import sys

from conftest import BENCH


def test_command_is_root_relative_and_quoted(bench_script, monkeypatch):
    common = bench_script("_common")
    note = "The machine's two workers were paused; nothing else ran."
    # run from inside benchmarks/ with a bare script name: the page still names benchmarks/x.py
    monkeypatch.chdir(BENCH)
    monkeypatch.setattr(sys, "argv", ["live_server.py", "--note", note, "--seconds", "60"])
    cmd = common.command()
    assert cmd.startswith("python benchmarks/live_server.py ")
    assert shlex.split(cmd) == ["python", "benchmarks/live_server.py", "--note", note, "--seconds", "60"]
    # a script outside the repository keeps its own path
    monkeypatch.setattr(sys, "argv", ["/opt/elsewhere/x.py", "-v"])
    assert shlex.split(common.command()) == ["python", "/opt/elsewhere/x.py", "-v"]
