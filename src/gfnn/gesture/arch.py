"""Layer geometry of the gesture recogniser's architectures (no torch: the runtime uses it too).

Every architecture is a stack of causal convolutions over frames, layer ``i`` with ``k_i`` taps
spaced ``d_i`` frames apart, so one runtime (batched and streaming), one file format and one
ONNX export serve all three:

* ``dilated`` (the thesis's model, §5.4.4, eq. 5.4-5.5, lines 3173-3214): ``K`` taps per layer,
  dilations ``1, K, K^2, ...``; receptive field ``K^(H+1)`` (64 for ``K = 4``, ``H = 2``).
* ``window``: the flat window MLP the thesis argues against (line 3166: "concatenate a window
  of recent frames ... as a big, unstructured vector"): the first layer is dense over the last
  ``K^(H+1)`` frames (one ``K^(H+1)``-tap layer), the others act per frame (1 tap); the same
  receptive field as ``dilated``.
* ``frame``: the single-frame MLP (line 3157: "take x_t as input"): every layer 1 tap.

The receptive field is ``1 + sum_i (k_i - 1) d_i``.
"""

from __future__ import annotations

ARCHITECTURES = ("dilated", "window", "frame")


def layer_geometry(arch: str, kernel: int, layers: int) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """``(taps per layer, dilation per layer)`` of ``layers`` layers (hidden + output) for base
    kernel ``kernel`` (``K``)."""
    if arch not in ARCHITECTURES:
        raise ValueError(f"unknown gesture architecture {arch!r}; known: {', '.join(ARCHITECTURES)}")
    if int(kernel) < 2:
        raise ValueError(f"the base kernel K must be >= 2, got {kernel}")
    if int(layers) < 1:
        raise ValueError(f"need at least one layer, got {layers}")
    k, n = int(kernel), int(layers)
    if arch == "dilated":
        return (k,) * n, tuple(k ** i for i in range(n))
    if arch == "window":
        return (k ** n,) + (1,) * (n - 1), (1,) * n
    return (1,) * n, (1,) * n


def receptive_field(taps, dilations) -> int:
    """Frames one output sees: ``1 + sum (k_i - 1) d_i``."""
    return 1 + sum((int(k) - 1) * int(d) for k, d in zip(taps, dilations))
