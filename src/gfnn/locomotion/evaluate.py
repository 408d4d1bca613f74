"""Evaluation of a locomotion controller (thesis §4.5.1, Table 4-2, figs. 4-4 to 4-7).

* :func:`evaluate_path`: one lap of the fixed closed path (:mod:`gfnn.locomotion.path`) at
  the varying requested speed, driven by a :class:`~gfnn.locomotion.controller.PathFollower`.
  Per frame: **path error** = distance from the root (Hips on the ground) to the path,
  nearest point searched in a window [-1 m, +4 m] around the previous progress (so a
  loop of the path passing nearby is never mistaken for the nearest); **actual speed** =
  per-frame root ground speed ``|p_{t+1} - p_t| fps`` averaged over a centred window of
  ``speed_window_s`` = 1 s (:func:`actual_speed`); **speed error** = ``|actual -
  requested|`` with the requested speed the profile at the frame's progress. Table 4-2
  statistics (median, mean, sd over frames) by :func:`error_stats`.
* :func:`motion_quality`: foot sliding during contact, bone-length drift, jerk, duty
  factors per speed band (the contact pattern) - the numerical stand-in for §4.5.2.
* :func:`free_rollout`: minutes of random stick control (:class:`RandomStick`); reports
  divergence.
* :func:`bootstrap_ratio`: ratio of mean statistics of two models across seeds with a
  percentile bootstrap interval (protocol §7).
* Plots (matplotlib, imported inside): :func:`plot_path` (fig. 4-6a),
  :func:`plot_speed` (fig. 4-7), :func:`plot_gamma` (fig. 4-4), :func:`plot_density`
  (fig. 4-5).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gfnn.fsutil import save_figure
from gfnn.locomotion.controller import Controller, PathFollower, RandomStick, Stick
from gfnn.locomotion.path import ClosedPath, SpeedProfile, evaluation_path, evaluation_speed_profile

__all__ = ["render_side_by_side", "start_test", "speed_lag", "dataset_contact_profile", "actual_speed", "step_speeds", "error_stats", "track_progress", "evaluate_path", "evaluate_trajectory",
           "motion_quality", "free_rollout", "bootstrap_ratio", "contact_profile", "SPEED_BANDS", "CONTROLLER_GROUND",
           "plot_path", "plot_speed", "plot_gamma", "plot_density", "table_4_2_markdown"]

SPEED_BANDS: tuple[tuple[float, float], ...] = ((0, 50), (50, 120), (120, 200), (200, 1e9))


def step_speeds(roots: np.ndarray, fps: float = 24.0) -> np.ndarray:
    """Root ground speed (cm/s) of each frame-to-frame step, ``|p_{t+1} - p_t| fps``:
    ``roots`` (T, 3) (y ignored) or (T, 2) planar -> (T - 1,)."""
    p = np.asarray(roots, dtype=np.float64)
    p = p[:, [0, 2]] if p.shape[-1] == 3 else p
    return np.linalg.norm(np.diff(p, axis=0), axis=1) * fps


def actual_speed(roots: np.ndarray, fps: float = 24.0, window_s: float = 1.0) -> np.ndarray:
    """Root ground speed (cm/s) per frame, averaged over a centred ``window_s`` window.

    ``roots`` (T, 3) (y ignored) or (T, 2) planar. Per-frame speed ``|p_{t+1} - p_t| fps``
    (the last frame repeats the previous value); window ``round(window_s fps)`` frames
    (``scipy.ndimage.uniform_filter1d``, edges by the nearest value).
    """
    from scipy.ndimage import uniform_filter1d

    if len(roots) < 2:
        return np.zeros(len(roots))
    v = step_speeds(roots, fps)
    v = np.append(v, v[-1])
    w = max(1, int(round(window_s * fps)))
    return uniform_filter1d(v, size=w, mode="nearest") if w > 1 else v


def error_stats(e: np.ndarray) -> dict:
    """Table 4-2 statistics of per-frame errors: median, mean, sd (population), n."""
    e = np.asarray(e, dtype=np.float64)
    e = e[np.isfinite(e)]
    if e.size == 0:
        return {"median": float("nan"), "mean": float("nan"), "sd": float("nan"), "n": 0}
    return {"median": float(np.median(e)), "mean": float(e.mean()), "sd": float(e.std()), "n": int(e.size)}


def speed_lag(requested: np.ndarray, actual: np.ndarray, fps: float = 24.0, max_lag_s: float = 5.0) -> dict:
    """How late the actual speed follows the requested one (a descriptive metric beside
    Table 4-2, for the thesis's remark that MANN responds with "a noticeable delay"): the
    lag in [0, max_lag_s] maximising the correlation of the two de-meaned series, and that
    correlation. Non-finite frames are dropped pairwise."""
    r = np.asarray(requested, dtype=np.float64)
    a = np.asarray(actual, dtype=np.float64)
    best = (0, -np.inf)
    for k in range(int(round(max_lag_s * fps)) + 1):
        x, y = r[: len(r) - k], a[k:]
        ok = np.isfinite(x) & np.isfinite(y)
        if ok.sum() < 2 * fps:
            break
        x, y = x[ok] - x[ok].mean(), y[ok] - y[ok].mean()
        den = np.sqrt((x * x).sum() * (y * y).sum())
        c = float((x * y).sum() / den) if den > 0 else 0.0
        if c > best[1]:
            best = (k, c)
    return {"lag_s": best[0] / fps, "correlation": best[1] if np.isfinite(best[1]) else float("nan")}


def track_progress(path: ClosedPath, roots: np.ndarray, start: float = 0.0, behind: float = 100.0,
                   ahead: float = 400.0) -> tuple[np.ndarray, np.ndarray]:
    """Sequential windowed nearest-point search: ``(progress (T,) unwrapped cm, distance (T,))``."""
    p = np.asarray(roots, dtype=np.float64)
    p = p[:, [0, 2]] if p.shape[-1] == 3 else p
    s = float(start)
    prog, dist = np.empty(len(p)), np.empty(len(p))
    for t in range(len(p)):
        s, d = path.nearest(p[t], s, behind, ahead)
        prog[t], dist[t] = s, d
    return prog, dist


def evaluate_trajectory(roots: np.ndarray, path: ClosedPath | None = None, profile: SpeedProfile | None = None,
                        fps: float = 24.0, speed_window_s: float = 1.0, extra_windows: Sequence[float] = (0.5, 2.0)
                        ) -> dict:
    """Path and speed errors of a root trajectory (T, 3) against ``path``/``profile``."""
    path = path or evaluation_path()
    profile = profile or evaluation_speed_profile()
    prog, dist = track_progress(path, roots)
    req = profile(prog / path.length)
    act = actual_speed(roots, fps, speed_window_s)
    out = {
        "frames": int(len(roots)), "progress": prog, "path_error": dist, "requested_speed": req,
        "actual_speed": act, "speed_error": np.abs(act - req), "laps": float(prog[-1] / path.length) if len(prog) else 0.0,
        "path": error_stats(dist), "speed": error_stats(np.abs(act - req)),
        "speed_window_s": speed_window_s,
    }
    out["speed_other_windows"] = {f"{w:g}s": error_stats(np.abs(actual_speed(roots, fps, w) - req))
                                  for w in extra_windows}
    return out


def evaluate_path(controller: Controller, path: ClosedPath | None = None, profile: SpeedProfile | None = None,
                  max_seconds: float = 285.0, speed_window_s: float = 1.0, laps: float = 1.0) -> dict:
    """Drive ``controller`` round ``laps`` of the path from progress 0 (protocol §6)."""
    path = path or evaluation_path()
    profile = profile or evaluation_speed_profile()
    fps = controller.spec.fps
    start = path.point_at(0.0)
    controller.reset(root=(start[0], 0.0, start[1]), yaw=float(path.yaw_at(0.0)))
    follower = PathFollower(path, profile)
    target = laps * path.length
    frames = controller.rollout(follower, int(round(max_seconds * fps)),
                                stop=lambda c: follower.progress >= target)
    roots = np.stack([f.root for f in frames])
    res = evaluate_trajectory(roots, path, profile, fps, speed_window_s)
    res["completed"] = bool(follower.progress >= target)
    res["lap_time_s"] = len(frames) / fps
    res["report"] = controller.report.to_dict()
    res["frames_list"] = frames
    return res


# ---------------------------------------------------------------------------------------
# motion quality
# ---------------------------------------------------------------------------------------
def _positions_motion(P: np.ndarray, skeleton: dict, fps: float):
    from gfnn.motion.quat import identity
    from gfnn.motion.skeleton import Motion, Skeleton

    par = np.asarray(skeleton["parents"], dtype=np.int64)
    sk = Skeleton(list(skeleton["names"]), par, np.asarray(skeleton["offsets"], dtype=np.float64))
    loc = P.copy()
    loc[:, 1:] = P[:, 1:] - P[:, par[1:]]
    return Motion(sk, fps, identity(P.shape[:2]), loc)


def contact_profile(P: np.ndarray, skeleton: dict, feet: Sequence[str], fps: float = 24.0,
                    root_index: int = 0, ground: float | None = None) -> dict:
    """Contacts of ``feet`` (gfnn.motion.foot_contacts), foot sliding, duty per speed band.

    ``P`` (T, J, 3) world joint positions. Sliding = mean horizontal speed (cm/s) of a foot
    over its contact frames; duty factor = contact fraction per foot among frames whose
    root speed (1 s window) lies in each of :data:`SPEED_BANDS`. ``ground``: the floor
    height the contacts are measured from; None takes each foot's 1st-percentile height
    (right for captured data; a model whose foot dips below the floor in a few frames moves
    that estimate down and loses its contacts, so rollouts pass the controller's ground
    plane, :data:`CONTROLLER_GROUND`).
    """
    from gfnn.motion.render import foot_contacts

    P = np.asarray(P, dtype=np.float64)
    m = _positions_motion(P, skeleton, fps)
    c = foot_contacts(m, list(feet), ground=ground)
    idx = [list(skeleton["names"]).index(f) for f in feet]
    fp = P[:, idx][..., [0, 2]]
    hv = np.zeros(fp.shape[:2])
    if len(P) > 1:
        hv[1:] = np.linalg.norm(np.diff(fp, axis=0), axis=-1) * fps
    slide = [float(hv[c[:, k], k].mean()) if c[:, k].any() else float("nan") for k in range(len(idx))]
    sp = actual_speed(P[:, root_index], fps, 1.0)
    duty = {}
    for lo, hi in SPEED_BANDS:
        sel = (sp >= lo) & (sp < hi)
        key = f"{lo:g}-{hi:g}" if hi < 1e8 else f"{lo:g}+"
        duty[key] = {"frames": int(sel.sum()),
                     "duty": [float(c[sel, k].mean()) if sel.any() else float("nan") for k in range(len(idx))]}
    finite = [v for v in slide if math.isfinite(v)]
    return {"contacts": c, "sliding_cm_s": slide, "sliding_mean_cm_s": float(np.mean(finite)) if finite else float("nan"),
            "contact_fraction": c.mean(axis=0).tolist(), "duty_by_speed": duty}


#: gliding (:func:`glide_fraction`): moving frames (root speed over 1 s >= GLIDE_MIN_SPEED cm/s) whose
#: feet move relative to the root at less than GLIDE_RATIO x the root speed (1 s windows)
GLIDE_MIN_SPEED = 50.0
GLIDE_RATIO = 0.1


def glide_fraction(P: np.ndarray, feet_index: Sequence[int], fps: float = 24.0, root_index: int = 0,
                   min_speed: float = GLIDE_MIN_SPEED, ratio: float = GLIDE_RATIO) -> dict:
    """How much of the motion *glides*: the root travels while the legs stand still (an
    autoregressive model collapsed to a frozen pose, a failure the speed and path errors
    cannot see). ``P`` (T, J, 3) world joint positions. Per frame, the feet's mean speed
    relative to the root and the root's speed, each averaged over a 1 s window; a frame glides
    when the root moves at ``>= min_speed`` cm/s and the feet at ``< ratio`` x that. In any
    gait the feet swing relative to the root at about the root's speed or more (stance feet
    move backwards at it), so real locomotion scores ~0."""
    P = np.asarray(P, dtype=np.float64)
    T = len(P)
    if T < 3:
        return {"glide_fraction": 0.0, "moving_frames": 0}
    rel = P[:, list(feet_index)] - P[:, root_index][:, None]
    fv = np.zeros(T)
    fv[1:] = np.linalg.norm(np.diff(rel, axis=0), axis=-1).mean(axis=1) * fps
    from scipy.ndimage import uniform_filter1d

    fv = uniform_filter1d(fv, size=max(min(int(round(fps)), T), 1), mode="nearest")
    rs = actual_speed(P[:, root_index], fps, 1.0)
    moving = rs >= min_speed
    glide = moving & (fv < ratio * rs)
    return {"glide_fraction": float(glide.sum() / moving.sum()) if moving.any() else 0.0,
            "moving_frames": int(moving.sum())}


#: the floor of every controller rollout: roots are emitted on the plane y = 0 (cm)
CONTROLLER_GROUND = 0.0


def motion_quality(P: np.ndarray, skeleton: dict, feet: Sequence[str], fps: float = 24.0,
                   ground: float | None = None) -> dict:
    """Foot sliding, bone-length drift and jerk of world joint positions ``P`` (T, J, 3);
    contacts measured from ``ground`` (:func:`contact_profile`)."""
    P = np.asarray(P, dtype=np.float64)
    par = np.asarray(skeleton["parents"], dtype=np.int64)
    off = np.asarray(skeleton["offsets"], dtype=np.float64)
    bones = np.flatnonzero((par >= 0) & (np.linalg.norm(off, axis=1) > 1e-3))
    rest = np.linalg.norm(off[bones], axis=1)
    L = np.linalg.norm(P[:, bones] - P[:, par[bones]], axis=-1)
    rel = np.abs(L / rest - 1.0)
    jerk = np.linalg.norm(np.diff(P, n=3, axis=0), axis=-1) * fps ** 3 if len(P) > 3 else np.zeros((0,))
    cp = contact_profile(P, skeleton, feet, fps, ground=ground)
    gl = glide_fraction(P, [list(skeleton["names"]).index(f) for f in feet], fps)
    return {
        "glide_fraction": gl["glide_fraction"],
        "bone_length_rel_error_mean": float(rel.mean()), "bone_length_rel_error_max": float(rel.max()),
        "bone_length_rel_error_p99": float(np.percentile(rel, 99)),
        "jerk_mean_cm_s3": float(jerk.mean()) if jerk.size else 0.0,
        "jerk_p99_cm_s3": float(np.percentile(jerk, 99)) if jerk.size else 0.0,
        "foot_sliding_cm_s": cp["sliding_cm_s"], "foot_sliding_mean_cm_s": cp["sliding_mean_cm_s"],
        "contact_fraction": cp["contact_fraction"], "duty_by_speed": cp["duty_by_speed"],
    }


def free_rollout(controller: Controller, minutes: float = 10.0, seed: int = 0, max_speed: float = 300.0) -> dict:
    """``minutes`` of :class:`RandomStick` control from the start pose; divergence report,
    speed range and motion quality."""
    fps = controller.spec.fps
    controller.reset()
    stick = RandomStick(seed, max_speed=max_speed, fps=fps)
    frames = controller.rollout(stick, int(round(minutes * 60 * fps)))
    P = np.stack([f.joint_positions for f in frames])
    roots = np.stack([f.root for f in frames])
    sp = actual_speed(roots, fps)
    out = {"seed": seed, "minutes": minutes, "report": controller.report.to_dict(),
           "diverged": controller.report.diverged, "finite": bool(np.isfinite(P).all()),
           "speed_p50": float(np.median(sp)), "speed_p99": float(np.percentile(sp, 99)),
           "max_joint_radius_cm": float(np.linalg.norm(P - roots[:, None], axis=-1).max())}
    if controller.skeleton is not None:
        out["quality"] = motion_quality(P, controller.skeleton, controller.spec.feet, fps, ground=CONTROLLER_GROUND)
    return out


def start_test(controller: Controller, speeds: Sequence[float] = (40, 60, 100, 150, 200, 250, 300),
               seconds: float = 6.0, tail_s: float = 2.0) -> dict:
    """Standstill start test (protocol amendment 2026-12-13 18:05): from the controller's
    start pose, a stick straight ahead at each speed for ``seconds``; the mean root ground
    speed over the last ``tail_s`` seconds per requested speed (cm/s), and (with the model's
    skeleton) the :func:`glide_fraction` of the second half of each run: a model that
    reaches the speed by sliding a frozen pose along scores ~1 there."""
    fps = controller.spec.fps
    n, tail = int(round(seconds * fps)), max(1, int(round(tail_s * fps)))
    feet = None
    if controller.skeleton is not None and all(f in controller.skeleton["names"] for f in controller.spec.feet):
        names = list(controller.skeleton["names"])
        feet = [names.index(f) for f in controller.spec.feet]
    out, glide = {}, {}
    for v in speeds:
        controller.reset()
        frames = controller.rollout(Stick(controller.yaw, float(v)), n)
        roots = np.stack([f.root for f in frames])
        sp = step_speeds(roots, fps)
        out[f"{float(v):g}"] = float(sp[-tail:].mean())
        if feet is not None:
            P = np.stack([f.joint_positions for f in frames[n // 2:]])
            glide[f"{float(v):g}"] = glide_fraction(P, feet, fps)["glide_fraction"]
    res = {"seconds": seconds, "tail_s": tail_s, "reached_cm_s": out}
    if glide:
        res["glide_fraction"] = glide
    return res


def bootstrap_ratio(a: Sequence[float], b: Sequence[float], n: int = 10_000, seed: int = 0,
                    stat: str = "mean", paired: bool = False) -> dict:
    """Ratio ``stat(a) / stat(b)`` over seeds with a 95 % percentile bootstrap interval
    (seeds of a and b resampled independently; ``paired``: a[i] and b[i] are the same seed's
    two models and are resampled together). ``stat``: "mean" or "sd" (sample sd)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.size < 1 or b.size < 1:
        raise ValueError("need at least one value per model")
    if paired and a.size != b.size:
        raise ValueError(f"a paired ratio needs one value per seed on both sides, got {a.size} and {b.size}")
    f = (lambda v, axis=-1: v.mean(axis=axis)) if stat == "mean" else \
        (lambda v, axis=-1: v.std(axis=axis, ddof=1) if v.shape[axis] > 1 else np.full(v.shape[:-1], np.nan))
    rng = np.random.default_rng(seed)
    ia = rng.integers(0, a.size, (n, a.size))
    ib = ia if paired else rng.integers(0, b.size, (n, b.size))
    with np.errstate(divide="ignore", invalid="ignore"):
        r = f(a[ia]) / f(b[ib])
        point = float(f(a[None])[0] / f(b[None])[0])
    # a resample whose denominator is 0 (e.g. every resampled seed equal: sd 0) gives +inf:
    # kept, as it bounds the interval from above; only 0/0 (NaN) is undefined and dropped
    nan = np.isnan(r)
    r = r[~nan]
    # order statistics (no interpolation: inf - inf would turn an infinite bound into NaN)
    lo, hi = (np.percentile(r, [2.5, 97.5], method="inverted_cdf") if r.size else (np.nan, np.nan))
    return {"ratio": point, "ci95": [float(lo), float(hi)], "n_a": int(a.size), "n_b": int(b.size), "stat": stat,
            "resamples": int(n), "resamples_undefined": int(nan.sum()), "paired": bool(paired)}


def table_4_2_markdown(rows: dict[str, dict]) -> str:
    """Markdown Table 4-2 from ``{name: {"path": stats, "speed": stats}}``."""
    lines = ["| model | path median | path mean | path sd | speed median | speed mean | speed sd |",
             "|---|---|---|---|---|---|---|"]
    for name, r in rows.items():
        p, s = r["path"], r["speed"]
        lines.append(f"| {name} | {p['median']:.1f} | {p['mean']:.1f} | {p['sd']:.1f} | "
                     f"{s['median']:.1f} | {s['mean']:.1f} | {s['sd']:.1f} |")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------
# plots
# ---------------------------------------------------------------------------------------
def _save(fig, out) -> Path:
    return save_figure(fig, out, dpi=110, bbox_inches="tight")


def plot_path(out, path: ClosedPath | None = None, profile: SpeedProfile | None = None,
              trajectories: dict[str, np.ndarray] | None = None) -> Path:
    """Fig. 4-6a: the path with progress marks, coloured by requested speed; optional
    rollout root trajectories (name -> (T, 3))."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = path or evaluation_path()
    profile = profile or evaluation_speed_profile()
    fig, ax = plt.subplots(figsize=(7, 7))
    s = np.arange(len(path.points)) * path.spacing
    sc = ax.scatter(path.points[:, 0] / 100, path.points[:, 1] / 100, c=profile(s / path.length), s=2, cmap="viridis")
    fig.colorbar(sc, ax=ax, label="requested speed (cm/s)", shrink=0.7)
    for f in np.arange(0, 1, 0.1):
        q = path.point_at(f * path.length) / 100
        ax.plot(*q, "k.")
        ax.annotate(f"{f:.0%}", q, textcoords="offset points", xytext=(4, 4), fontsize=8)
    for name, r in (trajectories or {}).items():
        r = np.asarray(r)
        ax.plot(r[:, 0] / 100, r[:, 2] / 100, lw=0.8, label=name)
    if trajectories:
        ax.legend(fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_title("Evaluation path (fig. 4-6a)")
    return _save(fig, out)


def plot_speed(out, results: dict[str, dict]) -> Path:
    """Fig. 4-7: requested (blue) vs actual (orange) speed against path progress, one panel
    per model (``results[name]`` from :func:`evaluate_path` / :func:`evaluate_trajectory`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = max(len(results), 1)
    fig, axes = plt.subplots(n, 1, figsize=(9, 2.2 * n), squeeze=False, sharex=True)
    for ax, (name, r) in zip(axes[:, 0], results.items()):
        L = evaluation_path().length
        x = np.asarray(r["progress"]) / L * 100
        ax.plot(x, r["requested_speed"], color="tab:blue", lw=1, label="requested")
        ax.plot(x, r["actual_speed"], color="tab:orange", lw=1, label="actual (1 s)")
        ax.set_ylabel("cm/s")
        ax.set_title(f"{name}: mean speed error {r['speed']['mean']:.1f} cm/s, path {r['path']['mean']:.1f} cm",
                     fontsize=9)
    axes[0, 0].legend(fontsize=8)
    axes[-1, 0].set_xlabel("path progress (%)")
    return _save(fig, out)


def plot_gamma(out, gammas: dict[str, np.ndarray], max_points: int = 20_000, seed: int = 0) -> Path:
    """Fig. 4-4: examples' (gamma_1 direction, gamma_2 velocity) per group (e.g. per gait)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(gammas)
    cols = min(n, 3)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.4 * rows), squeeze=False)
    rng = np.random.default_rng(seed)
    for ax, (name, g) in zip(axes.ravel(), gammas.items()):
        g = np.asarray(g)
        if len(g) > max_points:
            g = g[rng.choice(len(g), max_points, replace=False)]
        ax.scatter(g[:, 0], g[:, 1], s=1, alpha=0.3)
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.set_title(f"{name} ({len(g)})", fontsize=9)
        ax.set_xlabel("gamma_1 (direction)")
        ax.set_ylabel("gamma_2 (velocity)")
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    fig.tight_layout()
    return _save(fig, out)


def plot_density(out, original: np.ndarray, restructured: np.ndarray, resolution: int = 64) -> Path:
    """Fig. 4-5: KDE density of the original and restructured grid coordinates."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gfnn.locomotion.kde import density_on_grid

    fig, axes = plt.subplots(1, 2, figsize=(9, 4))
    for ax, (name, g) in zip(axes, (("original", original), ("restructured", restructured))):
        a, b, d = density_on_grid(g, resolution)
        im = ax.imshow(d, origin="lower", extent=(0, 1, 0, 1), aspect="auto", cmap="magma")
        fig.colorbar(im, ax=ax, shrink=0.8)
        ax.set_title(f"{name} ({len(g)} examples)")
        ax.set_xlabel("gamma_1 (direction)")
        ax.set_ylabel("gamma_2 (velocity)")
    return _save(fig, out)


def dataset_contact_profile(source: str = "synthetic", minutes: float = 20.0, seed: int = 0, spec=None) -> dict:
    """Contact statistics (duty per speed band, contact fraction, sliding) of a dataset's
    training clips, the reference the rollouts' contact pattern is compared with."""
    from gfnn.locomotion.dataset import load_clips

    train, _, spec, _, skel = load_clips(source, minutes=minutes, test_minutes=0.1, seed=seed, spec=spec)
    per = {}
    tot = {}
    for name, m in train.items():
        if m.num_frames < 30:
            continue
        cp = contact_profile(m.global_positions(), skel, spec.feet, spec.fps)
        per[name] = {k: v for k, v in cp.items() if k != "contacts"}
        for band, d in cp["duty_by_speed"].items():
            t = tot.setdefault(band, {"frames": 0, "contact_frames": np.zeros(len(spec.feet))})
            if d["frames"]:
                t["frames"] += d["frames"]
                t["contact_frames"] += np.asarray(d["duty"]) * d["frames"]
    pooled = {b: {"frames": t["frames"], "duty": (t["contact_frames"] / max(t["frames"], 1)).tolist()}
              for b, t in tot.items()}
    return {"source": source, "duty_by_speed": pooled, "clips": per}


def render_side_by_side(positions: dict[str, np.ndarray], skeleton: dict, out, fps: float = 24.0,
                        max_seconds: float | None = 20.0, start_seconds: float = 0.0,
                        out_fps: float | None = 12.0) -> Path:
    """One GIF/MP4 of several rollouts side by side (e.g. GFNN and MANN on the evaluation
    path): the world joint positions ``(T, J, 3)`` of each in its own panel, each camera
    following its own character, on one clock (:func:`gfnn.motion.render.render_clips`)."""
    from gfnn.motion.render import render_clips

    motions = [_positions_motion(np.asarray(p, dtype=np.float64), skeleton, fps) for p in positions.values()]
    return render_clips(motions, out, fps=out_fps, max_seconds=max_seconds, titles=list(positions),
                        start_seconds=start_seconds)
