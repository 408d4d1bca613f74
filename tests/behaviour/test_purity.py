"""The semantic level imports no torch and no model (STYLE.md; thesis §5.2)."""

from __future__ import annotations

import subprocess
import sys


def test_behaviour_imports_no_torch():
    code = (
        "import sys, gfnn.behaviour, gfnn.behaviour.cli, gfnn.behaviour.diagram, gfnn.behaviour.simulate;"
        "bad = [m for m in sys.modules if m == 'torch' or m.startswith(('torch.', 'gfnn.nn'))];"
        "print(bad); sys.exit(1 if bad else 0)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr
