"""Figures of the gesture recogniser: a take's timeline, fig. 5-4's progress bands, confusion."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gfnn.behaviour.directions import DISPLAY, LABELS
from gfnn.fsutil import save_figure
from gfnn.gesture.recording import NONE, Recording


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_take(rec: Recording, pred: np.ndarray, prog: np.ndarray, out: str | Path, seconds: float = 20.0) -> Path:
    """True and recognised class per frame (top) and true vs predicted progress (bottom)."""
    plt = _plt()
    n = min(len(rec), int(seconds * rec.fps))
    t = np.arange(n) / rec.fps
    fig, (a, b) = plt.subplots(2, 1, figsize=(11, 4.6), sharex=True, gridspec_kw={"height_ratios": [1.3, 1]})
    a.step(t, rec.labels[:n], where="post", color="0.3", lw=2.5, label="labelled (button)")
    a.step(t, pred[:n], where="post", color="tab:orange", lw=1.2, label="recognised")
    a.set_yticks(range(len(LABELS)), [DISPLAY[k] for k in LABELS], fontsize=7)
    a.legend(loc="upper right", fontsize=8)
    a.set_title(f"{rec.name}: per-frame recognition", fontsize=10)
    g = rec.labels[:n] != NONE
    b.plot(t, np.where(g, rec.progress[:n], np.nan), color="tab:blue", lw=2, label="true progress")
    b.plot(t, np.where(pred[:n] != NONE, prog[:n], np.nan), color="tab:cyan", lw=1, label="predicted")
    b.set_ylim(-0.05, 1.05)
    b.set_xlabel("time (s)")
    b.set_ylabel("progress")
    b.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return save_figure(fig, out, dpi=110)


def plot_progress_curve(curve: dict, out: str | Path, title: str = "") -> Path:
    """Fig. 5-4: mean predicted progress with its 50 % and 95 % bands, and accuracy."""
    plt = _plt()
    x = np.asarray(curve["bin_centres"])

    def arr(k):
        return np.array([np.nan if v is None else v for v in curve[k]])

    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.fill_between(x, arr("q025"), arr("q975"), color="tab:blue", alpha=0.15, label="95 % of predictions")
    ax.fill_between(x, arr("q25"), arr("q75"), color="tab:blue", alpha=0.35, label="50 %")
    ax.plot(x, arr("mean"), color="tab:cyan", lw=2, label="mean prediction")
    ax.plot([0, 1], [0, 1], color="navy", lw=2, label="actual progress")
    ax.plot(x, arr("accuracy"), color="tab:green", lw=1.5, label="classification accuracy")
    ax.set_xlabel("actual gesture progress")
    ax.set_ylabel("predicted progress / accuracy")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title(title or "Gesture progress prediction (cf. thesis fig. 5-4)", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, out, dpi=120)


def plot_confusion(counts, labels, out: str | Path, title: str = "") -> Path:
    """Row-normalised confusion matrix (rows: labelled class)."""
    plt = _plt()
    c = np.asarray(counts, float)
    r = c / np.maximum(c.sum(1, keepdims=True), 1)
    fig, ax = plt.subplots(figsize=(5.6, 4.8))
    im = ax.imshow(r, cmap="Blues", vmin=0, vmax=1)
    names = [DISPLAY.get(k, k) for k in labels]
    ax.set_xticks(range(len(names)), names, rotation=60, ha="right", fontsize=7)
    ax.set_yticks(range(len(names)), names, fontsize=7)
    for i in range(len(names)):
        for j in range(len(names)):
            if r[i, j] >= 0.01:
                ax.text(j, i, f"{r[i, j]:.2f}", ha="center", va="center", fontsize=6,
                        color="white" if r[i, j] > 0.5 else "black")
    ax.set_xlabel("recognised")
    ax.set_ylabel("labelled")
    ax.set_title(title or "Per-frame confusion (row-normalised)", fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.046)
    fig.tight_layout()
    return save_figure(fig, out, dpi=120)
