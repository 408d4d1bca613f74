"""Torch models: GFNN, PFNN, MANN, MLP over one expert-blending layer (thesis ch. 2.6, 3).

The names below load on first use (PEP 562), so that importing a submodule that needs no
torch (``gfnn.nn.cli``, mounted by ``gfnn --help``) does not import torch. The blending
function is ``gfnn.nn.blend.blend`` (``gfnn.nn.blend`` is its module).
"""

from __future__ import annotations

import importlib

__all__ = ["GFNN", "MANN", "MLP", "PFNN", "ExpertLinear", "Mixture", "count_parameters"]

_HOME = {"Mixture": "gfnn.nn.blend",
         **{n: "gfnn.nn.models" for n in ("GFNN", "MANN", "MLP", "PFNN", "ExpertLinear", "count_parameters")}}


def __getattr__(name: str):
    if name in _HOME:
        value = getattr(importlib.import_module(_HOME[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'gfnn.nn' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
