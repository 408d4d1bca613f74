"""Can the framework run in a VR loop? Per-tick cost of the whole fight loop, and what
``gfnn serve`` delivers in real time to several people at once.

The thesis runs its framework inside a VR application at 90 Hz but reports no timings for
it (§5.2-5.7). Two measurements, on this machine's CPU, with the shipped default models:

1. **Per-tick cost** (offline, one process, one thread): every 90 Hz tick of
   :class:`gfnn.interaction.session.FightSession` with its online score (as ``gfnn serve``) timed with ``perf_counter`` over 60 s
   fights of bot ``steady`` (seeds 0-2) in conditions C, A and D. A VR frame at 90 Hz has
   11.1 ms; the tick shares it with rendering. Reported: mean, p50, p99 and max per tick,
   and per animation tick (every third, where the defence GFNN or a clip runs).
2. **Real-time delivery** (``gfnn serve`` in a subprocess, clients in this process):
   ``n`` = 1, 2, 4, 8 concurrent human fights (condition D), each client sending a scripted
   person's devices (:func:`gfnn.interaction.live.scripted_person`) at 90 Hz for 20 s, with
   their send time ``t`` (the server resamples by it). Reported:
   frames received per second, the inter-arrival time of frames (p50, p99: 33.3 ms is on
   time), the server's clock lag (``live.lag_s``: how far the fight fell behind real time)
   and the recognised strikes (the same take for every client: they should agree).

    python benchmarks/live_server.py [--seconds 60] [--clients 1,2,4,8] [--live-seconds 20]
    python benchmarks/live_server.py --report-only

Other work on the machine distorts both measurements: the page records the load average.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import RESULTS, ROOT, metadata, write_json  # noqa: E402

JSON = RESULTS / "live_server.json"
PAGE = ROOT / "docs" / "results" / "live_server.md"
FIG = ROOT / "docs" / "results" / "figures" / "live_server.png"
BUDGET_MS = 1000.0 / 90.0


def _q(v, qs=(50, 99)) -> dict:
    v = np.asarray(v, float)
    return {"mean": float(v.mean()), **{f"p{q}": float(np.percentile(v, q)) for q in qs}, "max": float(v.max()),
            "n": int(len(v))}


# ---------------------------------------------------------------------------- 1. per tick

def tick_costs(seconds: float, seeds) -> dict:
    from gfnn.interaction.bots import make_bot
    from gfnn.interaction.cli import DEFAULT_GESTURE, DEFAULT_SWORD
    from gfnn.interaction.session import FightConfig, FightSession, load_models

    from gfnn.runtime.threads import get_blas_threads, set_blas_threads

    set_blas_threads(1)  # as gfnn fight and gfnn serve do
    g, s = load_models(DEFAULT_GESTURE, DEFAULT_SWORD)
    out = {"blas_threads": get_blas_threads()}
    for cond in ("C", "A", "D"):
        all_t, anim_t = [], []
        for seed in seeds:
            cfg = FightConfig(condition=cond, bot="steady", seconds=seconds, seed=seed)
            bot = make_bot(cfg.bot, cfg.seed, cfg.seconds, distance_cm=cfg.distance_cm)
            sess = FightSession(cfg, g, s, online=True)   # with the running score, as gfnn serve
            rec, sw = bot.recording, bot.sword
            T = min(bot.frames, int(round(seconds * 90)))
            ts = np.empty(T)
            for k in range(T):
                t0 = time.perf_counter()
                sess.tick(rec.positions[k], rec.rotations[k], rec.valid[k], sw.hilt[k], sw.tip[k], sw.valid[k])
                ts[k] = time.perf_counter() - t0
            all_t.append(ts * 1e3)
            anim_t.append(ts[::3] * 1e3)
        a, b = np.concatenate(all_t), np.concatenate(anim_t)
        out[cond] = {"tick_ms": _q(a), "animation_tick_ms": _q(b),
                     "ticks_over_budget": float((a > BUDGET_MS).mean()), "hist_ms": a.tolist()[:: max(1, len(a) // 20000)]}
        print(f"  {cond}: tick mean {a.mean():.2f} ms, p99 {np.percentile(a, 99):.2f} ms, max {a.max():.1f} ms; "
              f"animation tick p99 {np.percentile(b, 99):.2f} ms", flush=True)
    return out


# ---------------------------------------------------------------------------- 2. real time

def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def _client(url: str, seconds: float, stream, index: int) -> dict:
    import aiohttp

    pos, rot, valid, hand, height = stream
    arrivals, strikes = [], None
    async with aiohttp.ClientSession() as http:
        async with http.ws_connect(url, max_msg_size=1 << 22) as ws:
            await ws.send_str(json.dumps({"type": "start", "player": "human", "condition": "D", "seed": index,
                                          "seconds": seconds, "hand": hand, "height_cm": height}))
            ready = json.loads((await ws.receive(timeout=120)).data)
            assert ready["type"] == "ready", ready
            t0 = time.monotonic()
            end = None

            async def sender():
                k = 0
                while k < len(pos) and not ws.closed and end is None:
                    due = int((time.monotonic() - t0) * 90) + 1
                    while k < min(due, len(pos)):
                        dev = [None if not valid[k, d] else [*map(float, pos[k, d]), *map(float, rot[k, d])]
                               for d in range(3)]
                        await ws.send_str(json.dumps({"type": "track", "t": round(t0 + k / 90, 5), "head": dev[0],
                                                      "left": dev[1], "right": dev[2]}))
                        k += 1
                    await asyncio.sleep(max(0.0, t0 + (k + 0.5) / 90 - time.monotonic()))

            task = asyncio.create_task(sender())
            async for msg in ws:
                m = json.loads(msg.data)
                if m["type"] == "frame":
                    arrivals.append(time.monotonic())
                elif m["type"] == "end":
                    end = m
                    break
            task.cancel()
    s = end["summary"]
    dt = np.diff(arrivals) * 1e3
    return {"frames": len(arrivals), "frames_per_s": len(arrivals) / max(arrivals[-1] - arrivals[0], 1e-9),
            "interval_ms": _q(dt), "lag_s": s["live"]["lag_s"], "strikes": s["score"]["strikes"],
            "samples_received": s["robustness"]["samples_received"],
            "held_ticks": s["robustness"]["held_ticks"], "stale_ticks": s["robustness"]["stale_ticks"],
            "dropped_messages": s["live"]["dropped_messages"]}


def _offline_strikes(stream, seconds: float, n: int) -> list[int]:
    """The strikes the same scripted person gets when every sample reaches its tick (no
    clock): the reference for the real-time runs (client ``i`` fights seed ``i``)."""
    from gfnn.interaction.cli import DEFAULT_GESTURE, DEFAULT_SWORD
    from gfnn.interaction.live import HumanPlayer, LiveFight
    from gfnn.interaction.session import FightConfig, load_models
    from gfnn.runtime.threads import set_blas_threads

    set_blas_threads(1)
    g, s = load_models(DEFAULT_GESTURE, DEFAULT_SWORD)
    pos, rot, valid, hand, height = stream
    out = []
    for seed in range(n):
        pl = HumanPlayer(hand, height_cm=height)
        live = LiveFight(FightConfig(condition="D", seconds=seconds, seed=seed), g, s, player=pl)
        for k in range(live.total_ticks):
            pl.update(pos[k], rot[k], valid[k], k / 90.0)
            live.tick(now=k / 90.0)
        out.append(live.session.score.strikes)
    return out


def realtime(clients, seconds: float) -> dict:
    from gfnn.interaction.live import scripted_person

    port = _free_port()
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.Popen([str(ROOT / ".venv" / "bin" / "gfnn"), "serve", "--port", str(port),
                             "--max-fights", str(max(clients))], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        import urllib.request

        for _ in range(300):
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{port}/health", timeout=1).read()
                break
            except OSError:
                time.sleep(0.2)
        stream = scripted_person("steady", 0, seconds + 1.0)
        out = {"offline_strikes": _offline_strikes(stream, seconds, max(clients))}
        print(f"  offline reference strikes per seed: {out['offline_strikes']}", flush=True)
        for n in clients:
            async def go():
                return await asyncio.gather(*[_client(f"http://127.0.0.1:{port}/ws", seconds, stream, i)
                                              for i in range(n)])
            res = asyncio.run(go())
            iv = np.concatenate([[r["interval_ms"]["p50"]] for r in res])
            out[str(n)] = {"clients": res,
                           "frames_per_s_min": float(min(r["frames_per_s"] for r in res)),
                           "interval_p50_ms_median": float(np.median(iv)),
                           "interval_p99_ms_max": float(max(r["interval_ms"]["p99"] for r in res)),
                           "lag_s_max": float(max(r["lag_s"] for r in res)),
                           "strikes": [r["strikes"] for r in res]}
            print(f"  {n} client(s): frames/s >= {out[str(n)]['frames_per_s_min']:.1f}, interval p99 <= "
                  f"{out[str(n)]['interval_p99_ms_max']:.1f} ms, lag <= {out[str(n)]['lag_s_max']:.2f} s, "
                  f"strikes {out[str(n)]['strikes']}", flush=True)
        return out
    finally:
        proc.terminate()
        proc.wait(timeout=10)


# ---------------------------------------------------------------------------- report

def _conds(res):
    return [(k, v) for k, v in res["tick_costs"].items() if isinstance(v, dict)]


def report(res: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gfnn.fsutil import atomic_write_text

    FIG.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.6))
    for cond, c in _conds(res):
        ax[0].hist(c["hist_ms"], bins=np.linspace(0, max(12.0, BUDGET_MS * 1.1), 120), histtype="step",
                   label=f"condition {cond}", density=True)
    ax[0].axvline(BUDGET_MS, color="k", ls="--", lw=1, label="90 Hz frame (11.1 ms)")
    ax[0].set_xlabel("ms per 90 Hz tick (whole fight loop)")
    ax[0].set_yscale("log")
    ax[0].legend(fontsize=8)
    ns = sorted((k for k in res["realtime"] if k.isdigit()), key=int)
    ax[1].plot([int(n) for n in ns], [res["realtime"][n]["interval_p99_ms_max"] for n in ns], "o-",
               label="frame interval p99 (worst client)")
    ax[1].plot([int(n) for n in ns], [res["realtime"][n]["interval_p50_ms_median"] for n in ns], "s-",
               label="frame interval p50")
    ax[1].axhline(1000 / 30, color="k", ls="--", lw=1, label="30 fps (33.3 ms)")
    ax[1].set_xscale("log", base=2)
    ax[1].set_xlabel("concurrent fights (gfnn serve)")
    ax[1].set_ylabel("ms")
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(FIG, dpi=110)
    plt.close(fig)

    m = res["meta"]
    L = ["# Live fight: per-tick cost and real-time delivery", "",
         f"Made by `{m['command']}` at {m['git_commit'][:10]} on {m['date']} "
         f"({m['machine']['cpu']}, {m['machine']['cores']} cores; load average at start "
         f"{', '.join(f'{x:.2f}' for x in m['machine']['load_avg_at_start'])}). "
         f"Models: the shipped defaults (`src/gfnn/interaction/models/`). {res['note']}", "",
         "The thesis runs the framework inside its VR application at 90 Hz and reports no timings for it, "
         "so there is no thesis number to stand beside these.", "",
         "## 1. Per-tick cost of the whole loop (one thread)", "",
         f"Every 90 Hz tick of `FightSession` with its online score, as `gfnn serve` runs it (recogniser, events, "
         f"behaviour, contact geometry, every third tick the animation), "
         f"bot `steady`, seeds {', '.join(map(str, res['seeds']))}, {res['seconds']:g} s each, numpy's BLAS on "
         f"{res['tick_costs'].get('blas_threads')} thread(s) (as `gfnn fight` and `gfnn serve` set it). The budget of a "
         f"90 Hz frame is {BUDGET_MS:.1f} ms (shared with rendering).", "",
         "| condition | tick mean ms | p50 | p99 | max | animation tick p99 ms | ticks over 11.1 ms |",
         "|---|---|---|---|---|---|---|"]
    for cond, c in _conds(res):
        t, a = c["tick_ms"], c["animation_tick_ms"]
        L.append(f"| {cond} | {t['mean']:.2f} | {t['p50']:.2f} | {t['p99']:.2f} | {t['max']:.1f} | {a['p99']:.2f} | "
                 f"{100 * c['ticks_over_budget']:.2f} % |")
    L += ["", "## 2. Real-time delivery of `gfnn serve`", "",
          f"`n` concurrent human fights (condition D) in one server process; each client sends the same scripted "
          f"person's devices at 90 Hz for {res['live_seconds']:g} s and receives frames (30 per second expected).",
          "", "| fights | frames/s (worst) | frame interval p50 ms | p99 ms (worst) | clock lag s (worst) | "
          "held ticks (worst) | strikes recognised (offline reference) |", "|---|---|---|---|---|---|---|"]
    for n in ns:
        r = res["realtime"][n]
        ref = res["realtime"].get("offline_strikes", [])[:int(n)]
        drop = max(c.get("held_ticks", 0) for c in r["clients"])
        L.append(f"| {n} | {r['frames_per_s_min']:.1f} | {r['interval_p50_ms_median']:.1f} | "
                 f"{r['interval_p99_ms_max']:.1f} | {r['lag_s_max']:.2f} | {drop} | "
                 f"{', '.join(map(str, r['strikes']))} ({', '.join(map(str, ref))}) |")
    L += ["", "![per-tick cost and frame intervals](figures/live_server.png)", ""]
    disc = ROOT / "benchmarks" / "live_server_discussion.md"
    if disc.exists():
        L += [disc.read_text().strip(), ""]
    atomic_write_text(PAGE, "\n".join(L) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--clients", default="1,2,4,8")
    ap.add_argument("--live-seconds", type=float, default=20.0)
    ap.add_argument("--note", default="", help="a sentence for the page (e.g. what else ran on the machine)")
    ap.add_argument("--report-only", action="store_true")
    a = ap.parse_args()
    if a.report_only:
        report(json.loads(JSON.read_text()))
        return
    seeds = [int(x) for x in a.seeds.split(",")]
    clients = [int(x) for x in a.clients.split(",")]
    res = {"meta": metadata(seeds), "seeds": seeds, "seconds": a.seconds, "live_seconds": a.live_seconds,
           "note": a.note}
    print("per-tick cost", flush=True)
    res["tick_costs"] = tick_costs(a.seconds, seeds)
    print("real-time delivery", flush=True)
    res["realtime"] = realtime(clients, a.live_seconds)
    write_json(JSON, res)
    report(res)
    print(f"wrote {JSON} and {PAGE}")


if __name__ == "__main__":
    main()
