"""Non-finite input handling shared by the runtimes (numpy :class:`~gfnn.runtime.model.RuntimeModel`
and the batched torch :class:`~gfnn.nn.crowd.CrowdRuntime`).

``on_invalid="raise"`` (default): a row with NaN/Inf in x or in a passed gamma raises
``ValueError`` naming the first bad row and its bad columns, before any work.
``on_invalid="hold"``: a bad row is replaced by the last good input seen *at that row
position* (row i of the previous calls: a character index in a crowd); the rows replaced by
the last call are in ``last_replaced``. A bad row with no good input yet still raises.
"""

from __future__ import annotations

import numpy as np

ON_INVALID = ("raise", "hold")


class RowGuard:
    """Per-row last-good-input memory for one runtime instance."""

    def __init__(self, on_invalid: str = "raise", overflow: bool = False):
        """``overflow``: the caller also marks rows that overflow once normalised as not finite
        (:class:`~gfnn.runtime.model.RuntimeModel` does), so the error says so."""
        if on_invalid not in ON_INVALID:
            raise ValueError(f"on_invalid must be one of {ON_INVALID}, got {on_invalid!r}")
        self.on_invalid = on_invalid
        self.overflow = bool(overflow)
        self._x: np.ndarray | None = None
        self._g: np.ndarray | None = None
        self._has_g: np.ndarray | None = None  # rows whose remembered input came with a gamma
        self.last_replaced: np.ndarray = np.zeros(0, np.int64)

    def check(self, x: np.ndarray, gamma: np.ndarray | None):
        """``(x, gamma)`` with bad rows replaced (hold) or a ValueError (raise)."""
        ok = np.isfinite(x).all(axis=1)
        if gamma is not None:
            ok &= np.isfinite(gamma).all(axis=1)
        if ok.all():
            if self.on_invalid == "hold":
                self._remember(x, gamma, np.arange(x.shape[0]))
            self.last_replaced = np.zeros(0, np.int64)
            return x, gamma
        bad = np.flatnonzero(~ok)
        r = int(bad[0])
        no_gamma = gamma is not None and (self._has_g is None or self._has_g.shape[0] <= bad.max()
                                          or not self._has_g[bad].all())
        if self.on_invalid == "raise" or self._x is None or self._x.shape[0] <= bad.max() or no_gamma:
            cols = np.flatnonzero(~np.isfinite(x[r])).tolist()
            what = f"x columns {cols}" if cols else "gamma"
            why = f"{what}; or too large once normalised" if self.overflow else what
            raise ValueError(f"input row {r} is not finite ({why}); pass finite "
                             "input or use on_invalid='hold'"
                             + (" (no good input seen yet at that row)" if self.on_invalid == "hold" else ""))
        x = x.copy()
        x[bad] = self._x[bad]
        if gamma is not None:
            gamma = gamma.copy()
            gamma[bad] = self._g[bad]
        self._remember(x, gamma, np.flatnonzero(ok))
        self.last_replaced = bad
        return x, gamma

    def _remember(self, x, gamma, rows):
        B = x.shape[0]
        if self._x is None or self._x.shape[0] < B:
            old_x, old_g, old_h = self._x, self._g, self._has_g
            self._x = np.zeros((B, x.shape[1]), np.float32)
            self._has_g = np.zeros(B, bool)
            self._g = None if old_g is None else np.zeros((B, old_g.shape[1]), np.float32)
            if old_x is not None:
                self._x[: old_x.shape[0]] = old_x
                self._has_g[: old_h.shape[0]] = old_h
                if old_g is not None:
                    self._g[: old_g.shape[0]] = old_g
        self._x[rows] = x[rows]
        if gamma is None:
            self._has_g[rows] = False
        else:
            if self._g is None:
                self._g = np.zeros((self._x.shape[0], gamma.shape[1]), np.float32)
            self._g[rows] = gamma[rows]
            self._has_g[rows] = True
