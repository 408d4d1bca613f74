"""Where a result came from: the git commit and the CPU a results JSON records (SPEC: every
committed result names its commit, date and machine).

Pure standard library, so any layer (``gfnn.motion``, ``gfnn.bench``, the locomotion
experiment, the scripts in ``benchmarks/``) can use it without importing another. Each
caller keeps its own JSON layout of the machine; these are the shared readings.
"""

from __future__ import annotations

import os
import platform
import subprocess
from pathlib import Path

__all__ = ["git_commit", "cpu_name"]


def git_commit(cwd: str | os.PathLike | None = None) -> str:
    """``git rev-parse HEAD`` in ``cwd`` (the current folder by default), or ``"unknown"``
    outside a checkout, without git, or if git does not answer within 10 s."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(cwd) if cwd is not None else None,
                             capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    commit = out.stdout.strip()
    return commit if out.returncode == 0 and commit else "unknown"


def cpu_name() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux), else what :mod:`platform` knows
    (``platform.processor()`` is often empty or just ``x86_64`` on Linux)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.startswith("model name"):
                    name = line.split(":", 1)[1].strip()
                    if name:
                        return name
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"
