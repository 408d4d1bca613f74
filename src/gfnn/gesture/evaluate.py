"""Evaluation of a gesture recogniser as in thesis §5.4.6 (Table 5-1, fig. 5-4), and more.

Per class (lines 3389-3393): **precision**, frames of the class correctly classified over all
frames predicted as that class; **recall**, over all frames of the class; **most correct**,
the fraction of *examples* (a complete gesture, or a continuous No-gesture stretch) whose
frames are mostly (more than half) classified correctly (Table 5-1's last column).

Progress (fig. 5-4): predicted vs true progress over the gesture, in bins of the true value
(mean, 50 % and 95 % bands, classification accuracy per bin); ``progress_mae_mid`` is the mean
absolute progress error on gesture frames whose true progress lies in the middle half
``[0.25, 0.75]``, where the thesis says the prediction "becomes close to the actual progress".

Ours, beyond the thesis: ``false_triggers_per_idle_min`` on takes with no gesture at all (a
trigger is a run of at least ``min_trigger_frames`` consecutive frames predicted as one
strike, the protocol's definition; ``false_trigger_runs_any_strike_per_idle_min`` counts runs
of strike frames of any class, so a flicker between two strikes is one run), the confusion
matrix, and 95 % bootstrap intervals over takes (players) for every per-class figure.
What the behaviour layer sees (:func:`event_stats`): the per-frame stream through
:class:`gfnn.behaviour.events.GestureEvents` (*player attacking* below progress 0.5, *player
attacked* from 0.5), matched to the labelled strikes: the share of strikes that produce an
*attacked* event with the right direction during the gesture (or within 100 ms after the
button's release), its latency from the press, and *attacked* events with no strike under
them (per minute of No-gesture time, and on the idle-only takes); ``events`` for the direct
bridge, ``events_debounced`` with the bridge's ``min_frames`` set to ``min_trigger_frames``.
All figures are computed from per-frame predictions of the numpy runtime
(:func:`~gfnn.gesture.runtime.predict_recording`, equal to the streaming recogniser); the
progress figures use the progress output on every gesture frame, whatever class was
recognised there (the streaming recogniser reports 0 while it recognises No gesture).
"""

from __future__ import annotations

import numpy as np

from gfnn.behaviour.directions import DISPLAY
from gfnn.gesture.body import TAU_THESIS
from gfnn.gesture.features import IDENTITY
from gfnn.gesture.recording import NONE, Recording
from gfnn.gesture.runtime import GestureModel, predict_recording, scores


def body_settings(model: GestureModel) -> dict:
    """The feature settings a model was trained with (``tau``, ``rotation``, ``q_ref``)."""
    b = model.config.get("body", {})
    return {"tau": float(b.get("tau", TAU_THESIS)), "rotation": str(b.get("rotation", "yaw")),
            "q_ref": np.asarray(b.get("q_ref", IDENTITY), dtype=np.float64)}


def predict_take(model: GestureModel, rec: Recording) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(predicted class (T,), scores (T, S + 1), progress (T,))`` for a take."""
    fps = float(model.config.get("body", {}).get("fps", rec.fps))
    if abs(rec.fps - fps) > 0.01 * fps:
        raise ValueError(f"take {rec.name!r} is at {rec.fps:.2f} Hz but the model was trained at {fps:.2f} Hz; "
                         "resample the take first")
    sc, prog = scores(predict_recording(model, rec, **body_settings(model)))
    return sc.argmax(-1), sc, prog


def confusion(y_true: np.ndarray, y_pred: np.ndarray, n: int) -> np.ndarray:
    """``C[i, j]``: frames of true class i predicted as j."""
    return np.bincount(y_true * n + y_pred, minlength=n * n).reshape(n, n)


def precision_recall(conf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    tp = np.diag(conf).astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        return tp / conf.sum(0), tp / conf.sum(1)


def take_stats(rec: Recording, pred: np.ndarray, prog: np.ndarray, n: int) -> dict:
    """Counts of one take, to be summed (or bootstrapped) over takes."""
    conf = confusion(rec.labels, pred, n)
    seg_total = np.zeros(n, int)
    seg_mostly = np.zeros(n, int)
    for c, a, b in rec.segments():  # per example, not per frame
        seg_total[c] += 1
        seg_mostly[c] += int(np.mean(pred[a:b] == c) > 0.5)
    g = rec.labels != NONE
    mid = g & (rec.progress >= 0.25) & (rec.progress <= 0.75)
    return {"conf": conf, "seg_total": seg_total, "seg_mostly": seg_mostly,
            "mid_abs_err": float(np.abs(prog[mid] - rec.progress[mid]).sum()), "mid_frames": int(mid.sum())}


def trigger_runs(pred: np.ndarray, min_frames: int, any_strike: bool = False) -> int:
    """Number of runs of one strike class (``any_strike``: of strike frames of any class)
    lasting at least ``min_frames`` frames."""
    pred = np.asarray(pred)
    if any_strike:
        pred = np.where(pred != NONE, 0, NONE)
    strike = pred != NONE
    edges = np.flatnonzero(np.diff(np.concatenate([[NONE], pred, [NONE]])) != 0)
    count = 0
    for a, b in zip(edges[:-1], edges[1:]):  # per run, not per frame
        if strike[a] and b - a >= min_frames:
            count += 1
    return count


def progress_curve(recs, progs, preds, bins: int = 20) -> dict:
    """Fig. 5-4: per bin of true progress, prediction mean and 50 % / 95 % bands, accuracy."""
    t = np.concatenate([r.progress[r.labels != NONE] for r in recs])
    p = np.concatenate([q[r.labels != NONE] for r, q in zip(recs, progs)])
    ok = np.concatenate([(c == r.labels)[r.labels != NONE] for r, c in zip(recs, preds)])
    idx = np.minimum((t * bins).astype(int), bins - 1)
    out = {"bin_centres": ((np.arange(bins) + 0.5) / bins).tolist(), "mean": [], "q025": [], "q25": [],
           "q75": [], "q975": [], "accuracy": [], "frames": []}
    for k in range(bins):
        s = idx == k
        v = p[s]
        out["frames"].append(int(s.sum()))
        if not s.any():
            for key in ("mean", "q025", "q25", "q75", "q975", "accuracy"):
                out[key].append(None)
            continue
        out["mean"].append(float(v.mean()))
        for key, q in (("q025", 2.5), ("q25", 25), ("q75", 75), ("q975", 97.5)):
            out[key].append(float(np.percentile(v, q)))
        out["accuracy"].append(float(ok[s].mean()))
    return out


def event_stats(rec: Recording, pred: np.ndarray, prog: np.ndarray, labels: tuple[str, ...],
                grace_frames: int = 9, min_frames: int = 1) -> dict:
    """Behaviour events of one take (see the module docstring), as counts to be summed.
    ``min_frames``: the bridge's debounce (:class:`~gfnn.behaviour.events.GestureEvents`)."""
    from gfnn.behaviour.events import GestureEvents

    ev = GestureEvents(min_frames=min_frames)
    fired = []  # (frame, name, direction)
    for t in range(len(pred)):  # the bridge is a per-frame state machine
        for e in ev.update(labels[pred[t]], float(prog[t])):
            fired.append((t, e.name, e.payload["direction"]))
    attacked = [(t, d) for t, n, d in fired if n == "player_attacked"]
    covered = np.zeros(len(pred), bool)
    out = {"strikes": 0, "detected": 0, "wrong_direction": 0, "latency_frames": [], "early_correct": 0}
    for c, a, b in rec.segments():
        if c == NONE:
            continue
        out["strikes"] += 1
        covered[a: min(b + grace_frames, len(pred))] = True
        hits = [t for t, d in attacked if a <= t < b + grace_frames and d == labels[c]]
        wrong = [t for t, d in attacked if a <= t < b + grace_frames and d != labels[c]]
        out["wrong_direction"] += int(bool(wrong) and not hits)
        if hits:
            out["detected"] += 1
            out["latency_frames"].append(hits[0] - a)
        out["early_correct"] += int(any(n == "player_attacking" and a <= t < b and d == labels[c] for t, n, d in fired))
    out["spurious"] = sum(1 for t, _ in attacked if not covered[t])
    out["spurious_attacking"] = sum(1 for t, n, _ in fired if n == "player_attacking" and not covered[t])
    out["uncovered_frames"] = int((~covered).sum())
    return out


def summarise_events(stats: list[dict], fps: float) -> dict:
    n = sum(s["strikes"] for s in stats)
    lat = np.concatenate([np.asarray(s["latency_frames"], float) for s in stats]) if stats else np.zeros(0)
    free = sum(s["uncovered_frames"] for s in stats) / fps / 60.0
    return {"strikes": n, "detected_fraction": sum(s["detected"] for s in stats) / n if n else None,
            "attacking_correct_fraction": sum(s["early_correct"] for s in stats) / n if n else None,
            "wrong_direction_fraction": sum(s["wrong_direction"] for s in stats) / n if n else None,
            "latency_ms_median": float(np.median(lat) / fps * 1000) if len(lat) else None,
            "latency_ms_p90": float(np.percentile(lat, 90) / fps * 1000) if len(lat) else None,
            "spurious_attacked_per_min": sum(s["spurious"] for s in stats) / free if free > 0 else None,
            "spurious_attacking_per_min": sum(s["spurious_attacking"] for s in stats) / free if free > 0 else None}


def _events(test, preds, idle_preds, labels, minutes: float, min_frames: int) -> dict:
    idle_ev = [event_stats(r, p, q, labels, min_frames=min_frames) for r, p, q in idle_preds]
    return {**summarise_events([event_stats(r, p, q, labels, min_frames=min_frames)
                                for r, (p, _, q) in zip(test, preds)], test[0].fps if test else 90.0),
            "idle_attacked_per_min": (sum(e["spurious"] for e in idle_ev) / minutes) if minutes > 0 else None,
            "idle_attacking_per_min": (sum(e["spurious_attacking"] for e in idle_ev) / minutes) if minutes > 0 else None,
            "bridge": f"gfnn.behaviour.events.GestureEvents(split=0.5, min_frames={min_frames})", "grace_ms": 100,
            "min_frames": min_frames}


def summarise(stats: list[dict], labels: tuple[str, ...]) -> dict:
    conf = sum(s["conf"] for s in stats)
    prec, rec = precision_recall(conf)
    tot = sum(s["seg_total"] for s in stats)
    mostly = sum(s["seg_mostly"] for s in stats)
    with np.errstate(invalid="ignore", divide="ignore"):
        most = mostly / tot
    mid = sum(s["mid_frames"] for s in stats)
    return {"precision": prec, "recall": rec, "most_correct": most, "examples": tot, "frames": conf.sum(1),
            "confusion": conf, "progress_mae_mid": sum(s["mid_abs_err"] for s in stats) / max(mid, 1)}


def _f(x):
    return None if x is None or not np.isfinite(x) else float(x)


def evaluate(model: GestureModel, test: list[Recording], idle: list[Recording] = (), *,
             min_trigger_frames: int = 5, bootstrap: int = 1000, seed: int = 0, bins: int = 20) -> dict:
    """Everything above for ``test`` takes (and ``idle`` takes for false triggers).

    Returns a JSON-ready dict with the keys of SPEC's ``gesture.json`` (``classes``,
    ``progress_mae_mid``, ``false_triggers_per_idle_min``) plus intervals and curves.
    """
    labels = model.labels
    n = len(labels)
    preds = [predict_take(model, r) for r in test]
    stats = [take_stats(r, p, q, n) for r, (p, _, q) in zip(test, preds)]
    s = summarise(stats, labels)
    rng = np.random.default_rng(seed)
    boot = {"precision": [], "recall": [], "most_correct": [], "progress_mae_mid": []}
    for _ in range(bootstrap):  # resampling takes (players), not frames
        pick = rng.integers(0, len(stats), len(stats))
        b = summarise([stats[i] for i in pick], labels)
        for k in boot:
            boot[k].append(b[k])

    def ci(key, i=None):
        v = np.asarray(boot[key], dtype=float)
        v = v[:, i] if i is not None else v
        v = v[np.isfinite(v)]
        return [float(np.percentile(v, 2.5)), float(np.percentile(v, 97.5))] if len(v) else None

    classes = {}
    for i, name in enumerate(labels):  # keyed by the thesis's names (Table 5-1, SPEC: "No gesture")
        classes[DISPLAY.get(name, name)] = {"id": name, "precision": _f(s["precision"][i]), "recall": _f(s["recall"][i]),
                         "most_correct": _f(s["most_correct"][i]), "examples": int(s["examples"][i]),
                         "frames": int(s["frames"][i]), "precision_ci95": ci("precision", i),
                         "recall_ci95": ci("recall", i), "most_correct_ci95": ci("most_correct", i)}
    idle_frames = sum(len(r) for r in idle)
    idle_trig = 0
    idle_trig_any = 0
    idle_strike_frames = 0
    idle_preds = []
    for r in idle:
        p, _, q = predict_take(model, r)
        idle_trig += trigger_runs(p, min_trigger_frames)
        idle_trig_any += trigger_runs(p, min_trigger_frames, any_strike=True)
        idle_strike_frames += int((p != NONE).sum())
        idle_preds.append((r, p, q))
    fps = test[0].fps if test else 90.0
    minutes = idle_frames / fps / 60.0
    gesture = np.array([lab != "none" for lab in labels])
    conf = s["confusion"]
    return {
        "classes": classes,
        "progress_mae_mid": float(s["progress_mae_mid"]),
        "progress_mae_mid_ci95": ci("progress_mae_mid"),
        "false_triggers_per_idle_min": (idle_trig / minutes) if minutes > 0 else None,
        "false_trigger_runs_any_strike_per_idle_min": (idle_trig_any / minutes) if minutes > 0 else None,
        "idle": {"takes": len(idle), "minutes": minutes, "triggers": idle_trig, "triggers_any_strike": idle_trig_any,
                 "strike_frame_fraction": idle_strike_frames / idle_frames if idle_frames else None,
                 "min_trigger_frames": min_trigger_frames},
        **{key: _events(test, preds, idle_preds, labels, minutes, mf)
           for key, mf in (("events", 1), ("events_debounced", min_trigger_frames))},
        "frame_accuracy": float(np.trace(conf) / conf.sum()),
        "strike_direction_accuracy": float(np.trace(conf[:-1, :-1]) / max(conf[gesture][:, gesture].sum(), 1)),
        "confusion": {"labels": list(labels), "counts": conf.tolist()},
        "progress_curve": progress_curve(test, [q for _, _, q in preds], [p for p, _, _ in preds], bins),
        "test": {"takes": len(test), "frames": int(conf.sum()), "minutes": conf.sum() / fps / 60.0},
        "bootstrap": {"resamples": bootstrap, "unit": "take (one player each)", "seed": seed},
    }
