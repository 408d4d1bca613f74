"""Generated-vs-real gait statistics report (docs/results/gait_stats.md, plots, JSON).

Generates ``minutes`` of procedural dog motion, measures it with :mod:`.stats` (the method
of the real-dog reference) and writes, side by side with the real dog's numbers
(:mod:`.reference`): ``docs/results/gait_stats.md``, ``docs/images/procedural_*.png`` and
``benchmarks/results/gait_stats.json`` (command, git commit, date, seed, config hash).
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import time
from pathlib import Path

import numpy as np

from gfnn.fsutil import atomic_write_text, save_figure
from gfnn.motion.procedural import reference as REF
from gfnn.motion.procedural.generator import GeneratorConfig, config_hash, generate, synthesize
from gfnn.motion.procedural.program import steady_track
from gfnn.motion.procedural.stats import GAIT_ORDER, clip_stats, params_dict, pooled_stats
from gfnn.provenance import cpu_name, git_commit

__all__ = ["write_report"]

_GAITS_SHOWN = ("walk", "pace", "trot", "canter/gallop")
_STEADY = (("walk", 70.0), ("pace", 100.0), ("trot", 190.0), ("canter_l", 200.0),
           ("gallop_l", 330.0))


def _machine() -> str:
    """The machine a report ran on (SPEC: every results JSON records it)."""
    import platform

    return f"{cpu_name()}; {os.cpu_count()} CPUs; {platform.platform()}"


def _savefig(fig, path: Path) -> None:
    save_figure(fig, path, close=False, dpi=110, bbox_inches="tight")


def _f(x, nd=2):
    if x is None:
        return "—"
    if isinstance(x, float) and not np.isfinite(x):
        return "—"
    return f"{x:.{nd}f}"


def _plots(clip: dict, gen: dict, img: Path, fps: float) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    out = []
    strides = clip["strides"]
    colors = {"walk": "tab:blue", "pace": "tab:orange", "trot": "tab:green",
              "canter/gallop": "tab:red", "irregular": "tab:gray", "walk_DS": "tab:purple"}
    # 1. speed ranges
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for k, g in enumerate(_GAITS_SHOWN):
        r = REF.REAL_GAITS[g]["speed_cm_s"]
        ax.plot([r["p0"], r["p100"]], [k + 0.15] * 2, color="k", lw=1)
        ax.plot([r["p5"], r["p95"]], [k + 0.15] * 2, color="k", lw=6, alpha=0.5)
        ax.plot(r["p50"], k + 0.15, "k|", ms=12)
        x = gen["gait"]["per_gait"].get(g)
        if x:
            s = x["speed_cm_s"]
            ax.plot([s["p0"], s["p100"]], [k - 0.15] * 2, color=colors[g], lw=1)
            ax.plot([s["p5"], s["p95"]], [k - 0.15] * 2, color=colors[g], lw=6, alpha=0.7)
            ax.plot(s["p50"], k - 0.15, "|", color=colors[g], ms=12)
    ax.set_yticks(range(len(_GAITS_SHOWN)), _GAITS_SHOWN)
    ax.set_xlabel("stride speed (cm/s): thick p5-p95, thin min-max; black = real dog")
    ax.set_title("Gait speed ranges: generated (colour) vs real (black)")
    p = img / "procedural_speed_ranges.png"
    _savefig(fig, p)
    plt.close(fig)
    out.append(p)
    # 2. stride frequency and duty factor vs speed
    fig, axs = plt.subplots(1, 2, figsize=(10, 3.6))
    for g in GAIT_ORDER:
        ss = [s for s in strides if s["gait"] == g]
        if not ss:
            continue
        v = np.array([s["speed_cm_s"] for s in ss]) / 100
        axs[0].scatter(v, [s["freq_hz"] for s in ss], s=4, color=colors[g], alpha=0.4, label=g)
        axs[1].scatter(v, [(s["duty"]["LF"] + s["duty"]["RF"]) / 2 for s in ss], s=4,
                       color=colors[g], alpha=0.4)
    fits = {"walk": (0.82, 0.57), "pace": (0.68, 0.80), "trot": (0.66, 0.70),
            "canter/gallop": (1.99, 0.07)}
    for g, (a, b) in fits.items():
        r = REF.REAL_GAITS[g]["speed_cm_s"]
        v = np.linspace(r["p5"], r["p95"], 10) / 100
        axs[0].plot(v, a + b * v, color=colors[g], lw=2.5, ls="--")
        m, sd = REF.REAL_GAITS[g]["duty_fore"]
        axs[1].errorbar(REF.REAL_GAITS[g]["speed_cm_s"]["p50"] / 100, m, yerr=sd, fmt="s",
                        color=colors[g], mec="k", ms=7, capsize=3)
    axs[0].set_xlabel("speed (m/s)")
    axs[0].set_ylabel("stride frequency (Hz)")
    axs[0].set_title("dots: generated strides; dashed: real-dog fits")
    axs[0].legend(markerscale=3, fontsize=7)
    axs[1].set_xlabel("speed (m/s)")
    axs[1].set_ylabel("fore duty factor")
    axs[1].set_title("dots: generated; squares: real mean ± sd")
    p = img / "procedural_freq_duty_vs_speed.png"
    _savefig(fig, p)
    plt.close(fig)
    out.append(p)
    # 3. turning envelope
    fig, axs = plt.subplots(1, 2, figsize=(10, 3.4), sharey=True)
    for ax, key, ref, lab in ((axs[0], "speed_turn", REF.REAL_TURN_BY_SPEED, "Hips speed"),
                              (axs[1], "speed_turn_trunk_centre_speed",
                               REF.REAL_TURN_BY_TRUNK_SPEED, "trunk-centre speed")):
        mids = [0.5 * (b[0] + b[1]) for b in ref]
        ax.plot(mids, [b[4] for b in ref], "k-o", ms=3, label="real p99")
        ax.plot(mids, [b[5] for b in ref], "k:", label="real max")
        gb = gen[key]["abs_turn_by_speed_bin"]
        ax.plot(mids, [b.get("abs_turn_p99", np.nan) for b in gb], "r-o", ms=3,
                label="generated p99")
        ax.plot(mids, [b.get("abs_turn_p100", np.nan) for b in gb], "r:", label="generated max")
        ax.set_xscale("symlog", linthresh=50)
        ax.set_xlabel(f"{lab} (cm/s, bin centres)")
        ax.legend(fontsize=7)
    axs[0].set_ylabel("|turn rate| (deg/s)")
    fig.suptitle("Turning envelope: sharp turns only when slow")
    p = img / "procedural_turn_envelope.png"
    _savefig(fig, p)
    plt.close(fig)
    out.append(p)
    # 4. secondary motion
    keys = ["hips_vert_amp", "hips_lat_amp", "trunk_pitch_amp", "pelvis_roll_amp",
            "shoulder_roll_amp", "head_pitch_amp", "head_yaw_amp", "neck_pitch_amp",
            "tail_yaw_amp", "tail_pitch_amp"]
    fig, axs = plt.subplots(2, 5, figsize=(13, 5))
    for ax, k in zip(axs.ravel(), keys):
        scale = 100.0 if k.startswith("hips") else 1.0
        for i, g in enumerate(_GAITS_SHOWN):
            m, sd = REF.REAL_GAITS[g]["secondary"][k]
            ax.errorbar(i - 0.12, m * scale, yerr=sd * scale, fmt="ks", ms=4, capsize=2)
            x = gen["gait"]["per_gait"].get(g)
            if x:
                ax.errorbar(i + 0.12, x["secondary"][k]["mean"] * scale,
                            yerr=x["secondary"][k]["sd"] * scale, fmt="o", color=colors[g],
                            ms=4, capsize=2)
        ax.set_xticks(range(len(_GAITS_SHOWN)), ["walk", "pace", "trot", "c/g"], fontsize=7)
        ax.set_title(k.replace("_amp", "") + (" (cm)" if scale > 1 else " (deg)"), fontsize=9)
    fig.suptitle("Secondary motion per stride (half peak-to-peak): real (black) vs generated")
    fig.tight_layout()
    p = img / "procedural_secondary_motion.png"
    _savefig(fig, p)
    plt.close(fig)
    out.append(p)
    return out


def _footfalls(cfg: GeneratorConfig, img: Path) -> tuple[Path, dict]:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(len(_STEADY), 1, figsize=(8, 1.3 * len(_STEADY)), sharex=True)
    info = {}
    for ax, (g, v) in zip(axs, _STEADY):
        tr = steady_track(g, v, 6.0, fps=cfg.fps, ramp_s=2.0)
        m, lab, _ = synthesize(tr, cfg, np.random.default_rng(0))
        c = clip_stats(m.global_positions(), m.skeleton.names, m.fps)
        sl = slice(int(3.0 * cfg.fps), int(5.5 * cfg.fps))
        meas = c["contacts"][sl]
        t = np.arange(meas.shape[0]) / cfg.fps
        for f, foot in enumerate(("LF", "RF", "LH", "RH")):
            on = meas[:, f]
            ax.fill_between(t, 3 - f - 0.4, 3 - f + 0.4, where=on, step="mid", color="k")
            ax.fill_between(t, 3 - f - 0.4, 3 - f + 0.4, where=lab.contacts[sl, f] & ~on,
                            step="mid", color="tab:red", alpha=0.5)
        ax.set_yticks([3, 2, 1, 0], ["LF", "RF", "LH", "RH"], fontsize=7)
        ax.set_ylabel(g.split("_")[0], rotation=0, ha="right", fontsize=9)
        info[g] = {"speed_cm_s": v}
    axs[-1].set_xlabel("time (s); black = measured contact (stats method), red = intended only")
    fig.suptitle("Generated footfall patterns (cf. thesis fig. 4-1)")
    p = img / "procedural_footfalls.png"
    _savefig(fig, p)
    plt.close(fig)
    return p, info


def _showcase_track(cfg: GeneratorConfig):
    """Idle, walk, trot, gallop, pace, turning walk: a fixed track for figures."""
    from scipy.ndimage import uniform_filter1d

    from gfnn.motion.procedural.program import ControlTrack

    segs = (("idle", 0, 0, 1.0), ("walk", 70, 0, 2.5), ("trot", 190, 0, 2.5),
            ("gallop_l", 330, 0, 2.5), ("pace", 100, 0, 2.0), ("walk", 40, 90, 2.5))
    names = [g.name for g in cfg.gaits]
    sp, tr, ga = [], [], []
    for g, v, w, d in segs:
        n = int(d * cfg.fps)
        sp += [v] * n
        tr += [w] * n
        ga += [names.index(g)] * n
    win = int(cfg.fps)
    sp = uniform_filter1d(np.asarray(sp, float), win, mode="nearest")
    tr = uniform_filter1d(np.asarray(tr, float), win, mode="nearest")
    return ControlTrack(sp, tr, np.asarray(ga), sp.copy(), tr.copy(), [])


def _poses(cfg: GeneratorConfig, img: Path, gif: bool) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    out = []
    fig, axs = plt.subplots(4, 1, figsize=(12, 9))
    for ax, (g, v) in zip(axs, (("idle", 0.0), ("walk", 70.0), ("trot", 190.0),
                                ("gallop_l", 330.0))):
        track = (steady_track("walk", 0.0, 6.0, ramp_s=7.0) if g == "idle"
                 else steady_track(g, v, 6.0, ramp_s=2.0))
        m, _, _ = synthesize(track, cfg, np.random.default_rng(0))
        P = m.global_positions()
        par = m.skeleton.parents
        frames = np.arange(0, 96, 24) if g == "idle" else np.arange(72, 136, 8)
        for k, t in enumerate(frames):
            off = k * 90 - P[t, 0, 2]
            for j in range(1, len(par)):
                nm = m.skeleton.names[j]
                col = "tab:blue" if "Left" in nm else "tab:red" if "Right" in nm else "k"
                ax.plot([P[t, j, 2] + off, P[t, par[j], 2] + off], [P[t, j, 1], P[t, par[j], 1]],
                        color=col, lw=1.2)
        ax.set_aspect("equal")
        ax.axhline(0, color="gray", lw=0.5)
        ax.set_ylabel(g.split("_")[0])
        ax.set_xticks([])
    fig.suptitle("Procedural dog, side view (forward = right; blue left limbs, red right "
                 "limbs; idle every 24th frame, others every 8th)")
    p = img / "procedural_poses.png"
    _savefig(fig, p)
    plt.close(fig)
    out.append(p)
    if gif:
        from gfnn.motion.procedural.skeleton_dog import FEET, FOOT_JOINTS
        from gfnn.motion.render import render_clip

        m, lab, _ = synthesize(_showcase_track(cfg), cfg, np.random.default_rng(0))
        feet = [m.skeleton.names.index(FOOT_JOINTS[f]) for f in FEET]
        p = render_clip(m, img / "procedural_dog.gif", fps=12, max_seconds=13,
                        contacts=lab.contacts, feet=feet, dpi=40, size=3.5,
                        title="procedural dog: idle, walk, trot, gallop, pace, turn")
        out.append(Path(p))
    return out


def _md(gen: dict, checks: list[dict], meta: dict, imgs: list[Path], docs: Path) -> str:
    L = []
    a = L.append
    a("# Procedural dog vs real dog: gait statistics\n")
    a(f"Generated with `{meta['command']}` (git `{meta['git_commit'][:10]}`, {meta['date']}, "
      f"seed {meta['seed']}, {meta['minutes']:g} min at {meta['fps']:g} fps, config hash "
      f"`{meta['config_hash'][:16]}…`, generation {meta['generation_s']:.1f} s on this machine). "
      "All numbers also in `benchmarks/results/gait_stats.json`.\n")
    a("Real dog: `../shared/data/dog/stats/gait_stats.md` (MANN dog motion capture of Zhang, "
      "Starke, Komura and Saito, SIGGRAPH 2018, CC BY-NC 4.0; pooled over 15 clips). Both "
      "columns are measured with the same method (`gfnn.motion.procedural.stats`, a code "
      "version of the reference's method section: contacts by height < ground + 3 cm and "
      "speed < max(15 cm/s, 0.5 body speed), strides between left-hind touchdowns, "
      "Hildebrand classification). On the five real npz takes the code reproduces the "
      "reference's per-clip stride counts and gait labels (one stride of D1_031 differs: "
      "trot vs canter/gallop).\n")
    n_ok = sum(r["ok"] for r in checks)
    a(f"**Checks: {n_ok} / {len(checks)} within the real ranges** (criteria in "
      "`gfnn.motion.procedural.reference.compare`; failures listed at the end).\n")
    a("## Gaits (valid strides)\n")
    a("| gait | source | n | speed p5 / p50 / p95 (min–max) cm/s | f Hz p50 | DF fore / hind | "
      "LP | phase LF / RF / RH | flight |")
    a("|---|---|---|---|---|---|---|---|---|")
    per = gen["gait"]["per_gait"]
    for g in GAIT_ORDER:
        r = REF.REAL_GAITS.get(g)
        x = per.get(g)
        if r:
            s = r["speed_cm_s"]
            a(f"| {g} | real | {r['n']} | {s['p5']:.0f} / {s['p50']:.0f} / {s['p95']:.0f} "
              f"({s['p0']:.0f}–{s['p100']:.0f}) | {r['freq_hz']['p50']:.2f} | "
              f"{r['duty_fore'][0]:.2f} / {r['duty_hind'][0]:.2f} | {r['limb_phase']:.2f} | "
              f"{r['phase_rel_LH']['LF']:.2f} / {r['phase_rel_LH']['RF']:.2f} / "
              f"{r['phase_rel_LH']['RH']:.2f} | {r['flight']:.2f} |")
        if x:
            s = x["speed_cm_s"]
            ph = x["phase_rel_LH"]
            a(f"| {g} | **generated** | {x['n']} | {s['p5']:.0f} / {s['p50']:.0f} / "
              f"{s['p95']:.0f} ({s['p0']:.0f}–{s['p100']:.0f}) | "
              f"{x['stride_freq_hz']['p50']:.2f} | {x['duty_fore']['mean']:.2f} / "
              f"{x['duty_hind']['mean']:.2f} | {x['limb_phase']['circ_mean']:.2f} | "
              f"{ph['LF']['circ_mean']:.2f} / {ph['RF']['circ_mean']:.2f} / "
              f"{ph['RH']['circ_mean']:.2f} | {x['flight_fraction']:.2f} |")
    a("")
    a("Generated canter/gallop pools canter and rotary gallop with both leads (the real dog "
      "galloped with one lead only), so its mean phases are not comparable with the real "
      "one-lead gallop; the per-lead patterns are in `docs/procedural_dog.md`. Generated "
      "`irregular` strides are gait transitions (blended footfalls); they are reported, not "
      "checked.\n")
    subs = {g: per[g]["subtypes"] for g in per}
    a("Sub-types of generated strides: " + "; ".join(
        f"{g}: " + ", ".join(f"{k} {v}" for k, v in s.items()) for g, s in subs.items()) + "\n")
    a("Speed-range overlaps of generated gaits (p5–p95; min–max), cm/s:\n")
    for k, v in gen["gait"]["speed_range_overlaps"].items():
        p = v["p5_p95"]
        mm = v["min_max"]
        a(f"* {k}: " + (f"{p[0]:.0f}–{p[1]:.0f}" if p else "none") + "; "
          + (f"{mm[0]:.0f}–{mm[1]:.0f}" if mm else "none"))
    a("")
    a("Gait mix per speed bin (generated strides):\n")
    a("| speed cm/s | n | " + " | ".join(GAIT_ORDER) + " |")
    a("|---|---|" + "---|" * len(GAIT_ORDER))
    for b in gen["gait"]["gait_mix_by_speed_bin"]:
        a(f"| {b['speed_bin_cm_s'][0]}–{b['speed_bin_cm_s'][1]} | {b['n']} | "
          + " | ".join(str(b[g]) for g in GAIT_ORDER) + " |")
    a("")
    for pth in imgs:
        rel = os.path.relpath(pth, docs / "results")
        a(f"![{pth.stem}]({rel})\n")
    a("## Stride frequency vs speed (Theil–Sen, v in m/s)\n")
    a("| gait | real | generated |")
    a("|---|---|---|")
    real_fit = {"walk": "0.82 + 0.57 v", "pace": "0.68 + 0.80 v", "trot": "0.66 + 0.70 v",
                "canter/gallop": "1.99 + 0.07 v"}
    for g in _GAITS_SHOWN:
        x = per.get(g, {}).get("freq_vs_speed_fit", {})
        gtxt = (f"{x['theil_sen_a']:.2f} + {x['theil_sen_b']:.2f} v (R² {x['r2']:.2f})"
                if "theil_sen_a" in x else "—")
        a(f"| {g} | {real_fit[g]} | {gtxt} |")
    a("")
    a("## Turning envelope (|turn rate| deg/s by speed bin: p50 / p95 / p99 / max)\n")
    a("| speed bin cm/s | real (Hips speed) | generated (Hips speed) | real (trunk centre) | "
      "generated (trunk centre) |")
    a("|---|---|---|---|---|")
    g1 = gen["speed_turn"]["abs_turn_by_speed_bin"]
    g2 = gen["speed_turn_trunk_centre_speed"]["abs_turn_by_speed_bin"]
    for r1, r2, b1, b2 in zip(REF.REAL_TURN_BY_SPEED, REF.REAL_TURN_BY_TRUNK_SPEED, g1, g2):
        def fmt(b):
            if b["n"] == 0:
                return "—"
            return (f"{b['abs_turn_p50']:.0f} / {b['abs_turn_p95']:.0f} / "
                    f"{b['abs_turn_p99']:.0f} / {b['abs_turn_p100']:.0f} (n {b['n']})")
        a(f"| {r1[0]}–{r1[1]} | {r1[2]:.0f} / {r1[3]:.0f} / {r1[4]:.0f} / {r1[5]:.0f} | {fmt(b1)} "
          f"| {r2[2]:.0f} / {r2[3]:.0f} / {r2[4]:.0f} / {r2[5]:.0f} | {fmt(b2)} |")
    rho = gen["speed_turn"]["spearman_speed_vs_abs_turn_moving"]
    a(f"\nSpearman ρ(speed, |ω|) over moving frames: generated {rho:.2f}, real −0.29.\n")
    a("## Secondary motion (per-stride half peak-to-peak, mean ± sd; cm or deg)\n")
    a("| quantity | " + " | ".join(f"{g} real | {g} gen" for g in _GAITS_SHOWN) + " |")
    a("|---|" + "---|" * (2 * len(_GAITS_SHOWN)))
    for k in REF.REAL_GAITS["walk"]["secondary"]:
        sc = 100.0 if k.startswith("hips") else 1.0
        cells = []
        for g in _GAITS_SHOWN:
            m, sd = REF.REAL_GAITS[g]["secondary"][k]
            cells.append(f"{m * sc:.1f} ± {sd * sc:.1f}")
            x = per.get(g, {}).get("secondary", {}).get(k)
            cells.append(f"{x['mean'] * sc:.1f} ± {x['sd'] * sc:.1f}" if x else "—")
        a(f"| {k} | " + " | ".join(cells) + " |")
    a("")
    a("## Body dimensions (standing: upright, speed < 5 cm/s, four feet down; cm)\n")
    a("| quantity | real | generated |")
    a("|---|---|---|")
    st = gen["body_dims"]["standing"]
    for k, (m, sd) in REF.REAL_STANDING_CM.items():
        x = st.get(k)
        a(f"| {k} | {m:.1f} ± {sd:.1f} | "
          + (f"{x['mean'] * 100:.1f} ± {x['sd'] * 100:.1f}" if x else "—") + " |")
    a("\nBone lengths are the real dog's (to 0.01 cm) by construction; the rest pose "
      "directions are ours.\n")
    bad = [r for r in checks if not r["ok"]]
    a("## Failed checks\n")
    if not bad:
        a("None.\n")
    for r in bad:
        a(f"* {r['gait']} {r['quantity']}: generated {_f(r['generated'], 3)}, real "
          f"{_f(r['real'], 3)}, allowed {_f(r['allowed'][0], 3)}–{_f(r['allowed'][1], 3)}")
    return "\n".join(L) + "\n"


def write_report(minutes: float = 25.0, seed: int = 0, docs: Path = Path("docs"),
                 json_out: Path = Path("benchmarks/results/gait_stats.json"),
                 config: GeneratorConfig | None = None, gif: bool = True) -> list[Path]:
    cfg = GeneratorConfig() if config is None else config
    t0 = time.perf_counter()
    res = generate(minutes=minutes, seed=seed, config=cfg)
    gen_s = time.perf_counter() - t0
    m = res.motion
    clip = clip_stats(m.global_positions(), m.skeleton.names, m.fps)
    gen = pooled_stats([clip])
    from gfnn.motion.procedural.reference import compare

    checks = compare(gen)
    img = Path(docs) / "images"
    imgs = _plots(clip, gen, img, m.fps)
    ff, _ = _footfalls(cfg, img)
    imgs.insert(0, ff)
    extra = _poses(cfg, img, gif)
    meta = {"command": "", "git_commit": git_commit(Path(__file__).parent),
            "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "machine": _machine(), "seed": seed, "minutes": minutes, "fps": cfg.fps, "frames": m.num_frames,
            "config_hash": config_hash(cfg), "generation_s": gen_s}
    meta["command"] = (f"gfnn.motion.procedural.report.write_report(minutes={minutes:g}, "
                       f"seed={seed})  [CLI: python -m gfnn.motion.procedural.cli report "
                       f"--minutes {minutes:g} --seed {seed}]")
    md = _md(gen, checks, meta, imgs, Path(docs))
    md_path = Path(docs) / "results" / "gait_stats.md"
    atomic_write_text(md_path, md)
    payload = {**meta, "stats_params": params_dict(), "generated": gen, "checks": checks,
               "real_reference": {"source": "../shared/data/dog/stats/gait_stats.json "
                                  "(pooled_all)", "gaits": REF.REAL_GAITS,
                                  "turn_by_speed": REF.REAL_TURN_BY_SPEED,
                                  "turn_by_trunk_speed": REF.REAL_TURN_BY_TRUNK_SPEED}}
    atomic_write_text(Path(json_out), json.dumps(payload, indent=1, default=float))
    return [md_path, Path(json_out), *imgs, *extra]
