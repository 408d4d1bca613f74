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


def test_mean_ci_cuts_the_interval_at_the_quantitys_bounds(bench_script):
    common = bench_script("_common")
    wide = [0.1, 0.2, 4.0]                                   # three seeds, one far out: t-interval dips below 0
    free = common.mean_ci(wide)
    assert free["ci95"][0] < 0 and "ci95_clipped" not in free
    cut = common.mean_ci(wide, lower=0.0)
    assert cut["ci95"] == [0.0, free["ci95"][1]] and cut["ci95_clipped"] == [True, False]
    assert cut["mean"] == free["mean"] and cut["sd"] == free["sd"]
    assert common.ci_text(cut) == f"[0.000\u2020, {free['ci95'][1]:.3f}]"
    rate = common.mean_ci([0.88, 0.98, 0.93], lower=0.0, upper=1.0)   # upper end past 1 at n = 3
    assert rate["ci95"][1] == 1.0 and rate["ci95_clipped"] == [False, True]
    assert common.ci_text(rate, 2).endswith("1.00\u2020]")
    tight = common.mean_ci([0.5, 0.51, 0.52], lower=0.0, upper=1.0)  # inside the bounds: untouched, unmarked
    assert tight["ci95_clipped"] == [False, False] and "\u2020" not in common.ci_text(tight)
    assert tight["ci95"] == common.mean_ci([0.5, 0.51, 0.52])["ci95"]
    assert common.rebuilt_text({}) == ""
