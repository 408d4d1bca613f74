"""Seeing motion: foot contacts, footfall timelines (thesis fig. 4-1) and animated clips.

:func:`foot_contacts` is pure numpy and batched over frames; the plotting functions import
matplotlib when called. Thresholds are in centimetres (the internal unit); pass
``units_per_cm`` for data in other units (0.01 for metres).

Contact rule (the same as the real dog's measured statistics in
``../shared/data/dog/stats/gait_stats.md``): a foot is in contact when its height is below
``ground + height`` **and** its 3-D speed (smoothed over ``smooth`` frames) is below
``max(speed, speed_fraction * body speed)``, where the body speed is the root's horizontal
speed smoothed over about half a second. The ground per foot is the 1st percentile of its
height over the clip unless given. Gaps of at most ``fill_gaps`` frames are filled, then
contacts shorter than ``min_frames`` frames are dropped.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gfnn.fsutil import atomic_path, save_figure
from gfnn.motion.skeleton import Motion

__all__ = ["foot_contacts", "box_smooth", "plot_contacts", "render_clip", "render_clips", "skeleton_lines"]


def box_smooth(x: np.ndarray, width: int, axis: int = 0) -> np.ndarray:
    """Centred moving average of odd ``width`` along ``axis`` (edges use the edge value)."""
    width = int(width)
    if width <= 1:
        return np.asarray(x, dtype=np.float64)
    if width % 2 == 0:
        width += 1
    x = np.moveaxis(np.asarray(x, dtype=np.float64), axis, 0)
    h = width // 2
    pad = np.concatenate([np.repeat(x[:1], h, 0), x, np.repeat(x[-1:], h, 0)], 0)
    c = np.cumsum(np.concatenate([np.zeros_like(pad[:1]), pad], 0), 0)
    out = (c[width:] - c[:-width]) / width
    return np.moveaxis(out, 0, axis)


def _fill_and_prune(c: np.ndarray, fill_gaps: int, min_frames: int) -> np.ndarray:
    """Fill False gaps <= fill_gaps between True runs, then drop True runs < min_frames."""
    c = c.copy()
    T = c.shape[0]
    for f in range(c.shape[1]):
        col = c[:, f]
        for value, limit, interior in ((False, fill_gaps, True), (True, min_frames - 1, False)):
            if limit <= 0:
                continue
            d = np.diff(np.concatenate([[False], col == value, [False]]).astype(np.int8))
            starts = np.nonzero(d == 1)[0]
            ends = np.nonzero(d == -1)[0]
            for s, e in zip(starts, ends):
                if e - s <= limit and (not interior or (s > 0 and e < T)):
                    col[s:e] = not value
        c[:, f] = col
    return c


def foot_contacts(motion: Motion, feet: Sequence[str | int], height: float = 3.0,
                  speed: float = 15.0, speed_fraction: float = 0.5,
                  ground: float | Sequence[float] | None = None, up_axis: int = 1,
                  smooth: int = 3, body_window_s: float = 0.52, fill_gaps: int = 2,
                  min_frames: int = 2, units_per_cm: float = 1.0) -> np.ndarray:
    """Boolean foot contacts ``(T, F)`` for the joints ``feet`` (names or indices).

    ``height`` (cm above ground) and ``speed`` (cm/s) are the thresholds; the speed
    threshold grows to ``speed_fraction`` times the body (root horizontal) speed, because
    real feet roll and slip during stance. ``ground`` is the floor height per foot (in the
    motion's units); by default the 1st percentile of each foot's height.
    """
    idx = np.array([motion.skeleton.index(f) if isinstance(f, str) else int(f) for f in feet])
    T = motion.num_frames
    if T == 0:
        return np.zeros((0, len(idx)), bool)
    g = motion.global_positions()
    p = g[:, idx]  # (T, F, 3)
    h = p[..., up_axis]
    if ground is None:
        gnd = np.percentile(h, 1.0, axis=0)
    else:
        gnd = np.broadcast_to(np.asarray(ground, dtype=np.float64), (len(idx),))
    if T > 1:
        v = np.gradient(p, axis=0) * motion.fps
        root_v = np.gradient(g[:, 0], axis=0) * motion.fps
    else:
        v = np.zeros_like(p)
        root_v = np.zeros_like(g[:, 0])
    foot_speed = box_smooth(np.linalg.norm(v, axis=-1), smooth)
    horiz = [a for a in range(3) if a != up_axis]
    body = np.linalg.norm(root_v[:, horiz], axis=-1)
    body = box_smooth(body, max(1, int(round(body_window_s * motion.fps))))
    s = units_per_cm
    thr = np.maximum(speed * s, speed_fraction * body)[:, None]
    c = (h < gnd[None] + height * s) & (foot_speed < thr)
    return _fill_and_prune(c, fill_gaps, min_frames)


# ---------------------------------------------------------------- plots


def _atomic_save(fig, out: Path, **kw) -> Path:
    return save_figure(fig, out, close=False, **kw)


def plot_contacts(contacts: np.ndarray, fps: float, labels: Sequence[str], out=None,
                  title: str = "", ax=None, heights: np.ndarray | None = None,
                  height_label: str = "height"):
    """Footfall timeline like thesis fig. 4-1: one row per foot, dark where on the ground.

    ``contacts`` is ``(T, F)`` bool; ``heights`` ``(T, F)`` optionally adds a second panel
    with the foot heights. Saves a PNG when ``out`` is given; returns the figure.
    """
    import matplotlib

    if out is not None and ax is None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    contacts = np.asarray(contacts, bool)
    T, F = contacts.shape
    t = np.arange(T) / fps
    if ax is None:
        rows = 2 if heights is not None else 1
        fig, axes = plt.subplots(rows, 1, figsize=(8, 1.0 + 0.35 * F + (1.6 if rows == 2 else 0)),
                                 sharex=True, squeeze=False,
                                 gridspec_kw={"height_ratios": [F, 4][:rows]})
        ax = axes[0, 0]
    else:
        fig = ax.figure
        axes = None
    dt = 1.0 / fps
    for f in range(F):
        d = np.diff(np.concatenate([[0], contacts[:, f].astype(np.int8), [0]]))
        starts, ends = np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]
        ax.broken_barh([(s * dt, (e - s) * dt) for s, e in zip(starts, ends)],
                       (F - 1 - f + 0.15, 0.7), facecolors="0.15")
    ax.set_yticks(np.arange(F) + 0.5)
    ax.set_yticklabels(list(labels)[::-1])
    ax.set_ylim(0, F)
    ax.set_xlim(0, max(T * dt, dt))
    if title:
        ax.set_title(title)
    if heights is not None and axes is not None:
        hx = axes[1, 0]
        for f in range(F):
            hx.plot(t, heights[:, f], lw=0.8, label=labels[f])
        hx.set_ylabel(height_label)
        hx.legend(fontsize=7, ncol=F, loc="upper right")
        hx.set_xlabel("time (s)")
    else:
        ax.set_xlabel("time (s)")
    fig.tight_layout()
    if out is not None:
        _atomic_save(fig, Path(out), dpi=100)
        plt.close(fig)
    return fig


def skeleton_lines(parents: np.ndarray) -> np.ndarray:
    """``(B, 2)`` joint index pairs (parent, child) of the bones."""
    parents = np.asarray(parents)
    kids = np.nonzero(parents >= 0)[0]
    return np.stack([parents[kids], kids], axis=1)


def render_clip(motion: Motion, out: str | os.PathLike, fps: float | None = None,
                max_seconds: float | None = 10.0, size: float = 4.0, dpi: int = 60,
                radius: float | None = None, contacts: np.ndarray | None = None,
                feet: Sequence[int] | None = None, title: str | None = None,
                up_axis: int = 1, time_offset: float = 0.0, start_seconds: float = 0.0) -> Path:
    """Animated stick figure of ``motion`` to GIF (Pillow) or MP4 (when ffmpeg exists).

    The camera follows the root horizontally. ``fps`` (default: the clip's, capped at 24)
    sets the output frame rate by frame skipping. World axes y-up are shown z-up without
    changing handedness (plot axes = world z, x, y). ``contacts`` ``(T, F)`` with ``feet``
    (joint indices) marks planted feet in red. ``start_seconds``: first time drawn.
    """
    return render_clips([motion], out, fps, max_seconds, size, dpi, radius,
                        None if contacts is None else [contacts], feet,
                        None if title is None else [title], up_axis, time_offset, start_seconds)


def render_clips(motions: Sequence[Motion], out: str | os.PathLike, fps: float | None = None,
                 max_seconds: float | None = 10.0, size: float = 4.0, dpi: int = 60,
                 radius: float | None = None, contacts: Sequence[np.ndarray] | None = None,
                 feet: Sequence[int] | None = None, titles: Sequence[str] | None = None,
                 up_axis: int = 1, time_offset: float = 0.0, start_seconds: float = 0.0) -> Path:
    """Several clips side by side, one panel each with its own camera following its own
    root, on one clock (the first clip's frame rate; the shortest clip sets the end). See
    :func:`render_clip` for the options."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.animation import FFMpegWriter, PillowWriter

    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ValueError(f"render_clip: output must end in .gif or .mp4, got {out.name}")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise RuntimeError("render_clip: MP4 needs ffmpeg on PATH; write a .gif instead")
    if not motions:
        raise ValueError("render_clip: no clip to draw")
    perm = {1: [2, 0, 1], 2: [0, 1, 2], 0: [1, 2, 0]}[up_axis]
    gs = [m.global_positions()[..., perm] for m in motions]  # plot X, Y, Z with Z up
    src_fps = motions[0].fps
    fps = min(src_fps, 24.0) if fps is None else float(fps)
    step = max(1, int(round(src_fps / fps)))
    T = min(m.num_frames for m in motions)
    frames = np.arange(int(round(start_seconds * src_fps)), T, step)
    if max_seconds is not None:
        frames = frames[frames < (start_seconds + max_seconds) * src_fps]
    if frames.size == 0:
        raise ValueError("render_clip: the clip has no frames")
    n = len(motions)
    fig = plt.figure(figsize=(size * n, size), dpi=dpi)
    fig.subplots_adjust(0, 0, 1, 1, wspace=0.0)
    panels = []
    for i, (m, g) in enumerate(zip(motions, gs)):
        bones = skeleton_lines(m.skeleton.parents)
        ext = g[frames].reshape(-1, 3)
        r = radius
        if r is None:
            r = 0.8 * float(max(np.ptp(g[frames[0]], axis=0).max(), 1e-6))
        zmin = min(float(ext[:, 2].min()), 0.0)
        ztop = zmin + float(np.clip(float(ext[:, 2].max()) - zmin, 0.5 * r, 2.0 * r)) * 1.05
        ax = fig.add_subplot(1, n, i + 1, projection="3d")
        lines = [ax.plot([], [], [], color="0.2", lw=2)[0] for _ in bones]
        dots = ax.plot([], [], [], "o", color="tab:red", ms=4, ls="")[0]
        ttl = ax.text2D(0.03, 0.95, "", transform=ax.transAxes, fontsize=8)
        # a static ground grid over the drawn extent (cheap, gives a sense of motion)
        lo = ext[:, :2].min(0) - r
        hi = ext[:, :2].max(0) + r
        gx = np.linspace(lo[0], hi[0], max(20, int((hi[0] - lo[0]) / r * 2)))
        gy = np.linspace(lo[1], hi[1], max(20, int((hi[1] - lo[1]) / r * 2)))
        for x in gx:
            ax.plot([x, x], [lo[1], hi[1]], [0, 0], color="0.85", lw=0.5)
        for y in gy:
            ax.plot([lo[0], hi[0]], [y, y], [0, 0], color="0.85", lw=0.5)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_zticks([])
        ax.set_box_aspect((1, 1, (ztop - zmin) / (2 * r)), zoom=1.0)
        ax.view_init(elev=18, azim=-60)
        c = None if contacts is None else contacts[i]
        name = m.name if titles is None else titles[i]
        panels.append((ax, g, bones, lines, dots, ttl, r, zmin, ztop, c, name))

    def draw(k: int):
        f = frames[k]
        artists = []
        for ax, g, bones, lines, dots, ttl, r, zmin, ztop, c, name in panels:
            ctr = g[f, 0]
            ax.set_xlim(ctr[0] - r, ctr[0] + r)
            ax.set_ylim(ctr[1] - r, ctr[1] + r)
            ax.set_zlim(zmin, ztop)
            for ln, (a, b) in zip(lines, bones):
                ln.set_data_3d([g[f, a, 0], g[f, b, 0]], [g[f, a, 1], g[f, b, 1]], [g[f, a, 2], g[f, b, 2]])
            if c is not None and feet is not None:
                on = np.asarray(feet)[np.asarray(c[f], bool)]
                dots.set_data_3d(g[f, on, 0], g[f, on, 1], g[f, on, 2])
            ttl.set_text(f"{name}  t={time_offset + f / src_fps:5.2f}s")
            artists += [*lines, dots, ttl]
        return artists

    from matplotlib.animation import FuncAnimation

    anim = FuncAnimation(fig, draw, frames=len(frames), blit=False)
    out.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".mp4":
        writer = FFMpegWriter(fps=src_fps / step)
    else:
        writer = PillowWriter(fps=src_fps / step)
    try:
        with atomic_path(out, suffix=suffix) as tmp:
            anim.save(tmp, writer=writer, dpi=dpi)
    finally:
        plt.close(fig)
    return out
