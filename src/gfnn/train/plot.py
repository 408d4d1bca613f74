"""Training curves of one or more run folders (``gfnn model curves``).

Every trainer of gfnn (locomotion, gesture, sword, the synthetic benchmarks) writes the same
``train_log.csv`` (:mod:`gfnn.train.logs`); this draws, side by side, the training data loss
(the mean over each logging window; the L2 and smoothness terms are not part of it) and the
validation loss against the optimizer step, one colour per run, on a log scale. A run still
training is drawn as far as it has got.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from gfnn.train.logs import read_log
from gfnn.train.trainer import LOG_CSV

__all__ = ["CurveError", "run_label", "load_curves", "plot_curves"]


class CurveError(ValueError):
    """A run folder without a usable training log; the message names the folder."""


def run_label(folder: str | Path) -> str:
    """A short name for a run folder: ``.../gfnn_cubic_3x3/seed3`` -> ``gfnn_cubic_3x3/seed3``
    (a ``seedN`` folder keeps its parent's name), any other folder its own name."""
    p = Path(folder).resolve()
    return "/".join(p.parts[-2:]) if p.name.startswith("seed") else p.name


def load_curves(folders: Sequence[str | Path]) -> dict[str, dict[str, np.ndarray]]:
    """``label -> {"step", "loss", "val_step", "val_loss", "wall_time"}`` for each run folder
    (labels by :func:`run_label`, made unique by adding the folder's position when two runs
    share one). Raises :class:`CurveError` naming a folder with no ``train_log.csv`` rows."""
    out: dict[str, dict[str, np.ndarray]] = {}
    for i, folder in enumerate(folders):
        folder = Path(folder)
        log = folder / LOG_CSV if folder.is_dir() else folder
        if not log.is_file():
            raise CurveError(f"{folder}: no {LOG_CSV} (give the run folder a trainer wrote with --out)")
        rows = read_log(log)
        if not rows:
            raise CurveError(f"{log}: no complete rows yet (a run that has not logged its first window)")
        label = run_label(log.parent)
        if label in out:
            label = f"{label} ({i + 1})"
        tr = [r for r in rows if r["loss"] is not None]
        va = [r for r in rows if r["val_loss"] is not None]
        out[label] = {
            "step": np.array([r["step"] for r in tr], dtype=np.int64),
            "loss": np.array([r["loss"] for r in tr], dtype=np.float64),
            "val_step": np.array([r["step"] for r in va], dtype=np.int64),
            "val_loss": np.array([r["val_loss"] for r in va], dtype=np.float64),
            "wall_time": np.array([r["wall_time"] if r["wall_time"] is not None else np.nan for r in tr]),
        }
    return out


def plot_curves(folders: Sequence[str | Path], out: str | Path, *, title: str = "", log_y: bool = True) -> Path:
    """Draw the training and validation losses of ``folders`` to ``out`` (PNG/SVG/PDF by suffix,
    written atomically) and return the path."""
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gfnn.fsutil import save_figure

    curves = load_curves(folders)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharex=True)
    for n, (label, c) in enumerate(curves.items()):
        colour = f"C{n % 10}"
        if len(c["step"]):      # (a run of a few rows gets markers: one row is no line)
            axes[0].plot(c["step"], c["loss"], color=colour, lw=1.0, label=label,
                         marker="o" if len(c["step"]) <= 3 else None, ms=4)
        if len(c["val_step"]):
            axes[1].plot(c["val_step"], c["val_loss"], color=colour, lw=1.2, marker="o" if len(c["val_step"]) <= 3 else None,
                         ms=4,
                         label=f"{label} (lowest {c['val_loss'].min():.4g} at step {int(c['val_step'][c['val_loss'].argmin()]):,})")
    axes[0].set_title("training data loss (mean over each logging window)", fontsize=9)
    axes[1].set_title("validation loss", fontsize=9)
    if not any(len(c["val_step"]) for c in curves.values()):
        axes[1].text(0.5, 0.5, "no validation rows\n(no validation set, or none logged yet)", ha="center",
                     va="center", transform=axes[1].transAxes, fontsize=9, color="0.4")
    for ax in axes:
        ax.set_xlabel("optimizer step")
        ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))   # steps are whole numbers
        ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda x, _: f"{x:,.0f}"))
        if log_y and ax.lines:
            ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
        if ax.lines:
            ax.legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, out, dpi=110)
