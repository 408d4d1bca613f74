"""Judging the locomotion results by the pre-registered rules of
``docs/results/locomotion_protocol.md``: the schedule S of §4 (:func:`plateau_schedule`), the
claim verdicts of the 2026-12-13 amendments (:func:`verdict`, :func:`judge`), claims (d)-(e)
and our own entries' comparisons (:func:`extra_claims`), and the secondary comparison of the
``clamped`` setting (:func:`clamped_claims`). Pure functions of aggregated results; used by
:mod:`gfnn.locomotion.report`.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from gfnn.locomotion.experiment import ENTRY_DERIVED, JUDGED_SEEDS, THESIS_TABLE_4_2

__all__ = ["plateau_schedule", "verdict", "extra_claims", "clamped_claims", "judge", "RULES",
           "E_PARTS", "FREE_CONTROL_CLAIMS", "lost_runs", "ratio_claim", "headline_claims", "HEADLINE_CLAIMS", "LOST_CM", "LOST_FRACTION", "NOT_INTERPRETABLE"]


# ---------------------------------------------------------------------------------------
# schedule S (protocol §4)
# ---------------------------------------------------------------------------------------
def plateau_schedule(curves: Sequence[Sequence[tuple[int, float]]], unit: int = 25_000, window: int = 50_000,
                     tol: float = 0.01, max_steps: int = 300_000) -> dict[str, Any]:
    """Protocol §4: the smallest multiple ``s`` of ``unit`` after which the validation loss
    of *every* curve improved by less than ``tol`` (relative) over the following ``window``
    steps, i.e. ``min(v(t) for s < t <= s + window) > (1 - tol) v(s)``. Needs every curve to
    reach ``s + window``; returns ``{"S": s or None, "reason": ...}`` (None: no plateau
    within the curves, the full schedule applies)."""
    if not curves or any(len(c) == 0 for c in curves):
        return {"S": None, "reason": "missing validation curve"}
    maps = [dict(c) for c in curves]
    last = min(max(m) for m in maps)
    s = unit
    while s + window <= min(last, max_steps):
        ok = True
        for m in maps:
            if s not in m:
                ok = False
                break
            later = [v for t, v in m.items() if s < t <= s + window]
            if not later or not np.isfinite([m[s], *later]).all() or min(later) <= (1.0 - tol) * m[s]:
                ok = False  # a non-finite loss in the window never counts as a plateau
                break
        if ok:
            return {"S": s, "reason": f"validation loss improved < {tol:.0%} over the {window} steps after {s} "
                                      f"for every headline model"}
        s += unit
    return {"S": None, "reason": f"no plateau found up to step {last} (curves end there)"}


# ---------------------------------------------------------------------------------------
# claims (protocol §7 and the verdict amendment)
# ---------------------------------------------------------------------------------------
def verdict(ci: Sequence[float], rule: str, n_a: int, n_b: int, low: float = 0.8, high: float = 1.25,
            min_seeds: int = 2) -> str:
    """``"reproduced" | "not reproduced" | "inconclusive" | "insufficient seeds"`` for a ratio
    interval ``ci`` under ``rule``: "below1", "above1" or "within" ([low, high]); fewer than
    ``min_seeds`` seeds on either side: "insufficient seeds"."""
    if n_a < min_seeds or n_b < min_seeds:
        return "insufficient seeds"
    lo, hi = float(ci[0]), float(ci[1])  # an infinite bound is a real bound (a zero sd below)
    if np.isnan(lo) or np.isnan(hi):
        return "inconclusive"
    if rule == "below1":
        return "reproduced" if hi < 1 else ("not reproduced" if lo >= 1 else "inconclusive")
    if rule == "above1":
        return "reproduced" if lo > 1 else ("not reproduced" if hi <= 1 else "inconclusive")
    if rule == "within":
        if low <= lo and hi <= high:
            return "reproduced"
        return "not reproduced" if (hi < low or lo > high) else "inconclusive"
    raise ValueError(f"unknown rule {rule!r}")


def _values(models: dict, entry: str, key: str = "speed", seeds=None) -> list[tuple[int, float]]:
    """``(seed, mean)`` of ``entry``'s runs (of ``seeds`` only, if given) by seed: the mean of their
    ``key`` ("speed", "path" or "free_rejected": rejected frames per free rollout); runs
    without that field are left out."""
    return sorted((r.get("seed"), np.nan if r[key].get("mean") is None else r[key]["mean"])  # null: non-finite
                  for r in models.get(entry, {}).get("runs", []) if r.get(key) and (seeds is None or r.get("seed") in seeds))


def _seeds(models: dict, entry: str, key: str | None = None) -> set:
    """Seeds of ``entry``'s runs (that have ``key``, if given)."""
    return {r.get("seed") for r in models.get(entry, {}).get("runs", []) if key is None or r.get(key)}


#: a run has *lost the path* when more than LOST_FRACTION of its lap's frames lie more than
#: LOST_CM from the path (amendment 2026-12-14 02:06): its speed error then measures a dog
#: running at a request frozen by the lap's stalled progress, not speed control
LOST_CM, LOST_FRACTION = 300.0, 0.10
NOT_INTERPRETABLE = "not interpretable (path lost)"
#: the verdict column of a reading that is not a pre-registered claim
DESCRIPTIVE = "descriptive (no pre-registered rule)"


def lost_runs(models: dict, entry: str, seeds=None) -> int:
    """How many of ``entry``'s runs (of ``seeds`` only, if given) lost the path
    (``path_lost_fraction`` > LOST_FRACTION; a record reconstructed without the lap's frames
    carries the verdict alone, as ``path_lost``)."""
    return sum(1 for r in models.get(entry, {}).get("runs", []) if _lost(r) and (seeds is None or r.get("seed") in seeds))


def _lost(r: dict) -> bool:
    f = r.get("path_lost_fraction")
    return f > LOST_FRACTION if f is not None else bool(r.get("path_lost"))


def ratio_claim(models_a: dict, entry_a: str, models_b: dict, entry_b: str, key: str = "speed",
                stat: str = "mean", bootstrap_seed: int = 0, paired: bool = False, **fields) -> dict | None:
    """One claim's ratio: ``entry_a``'s per-run mean ``key`` ("speed", "path" or "free_rejected") over
    ``entry_b``'s, their mean (``stat="mean"``) or sd across seeds (``"sd"``, which needs two
    runs each) with its 95 % bootstrap interval, plus ``fields``. Speed claims carry
    ``lost_runs`` (both sides' runs that lost the path), which :func:`judge` turns into
    :data:`NOT_INTERPRETABLE` (amendment 2026-12-14 02:06). ``paired``: both sides restricted to
    the seeds they share (an entry derived from the other's runs, amendment 2026-12-14 03:45).
    None when either side has too few runs."""
    from gfnn.locomotion.evaluate import bootstrap_ratio

    # a derived entry's claims use its pre-registered seeds only; paired: the seeds both sides have
    sa = _seeds(models_a, entry_a, key) & set(JUDGED_SEEDS.get(entry_a, _seeds(models_a, entry_a, key)))
    sb = _seeds(models_b, entry_b, key) & set(JUDGED_SEEDS.get(entry_b, _seeds(models_b, entry_b, key)))
    if paired:
        sa = sb = sa & sb
    a = [v for _, v in _values(models_a, entry_a, key, sa)]
    b = [v for _, v in _values(models_b, entry_b, key, sb)]
    if not a or not b or (stat == "sd" and (len(a) < 2 or len(b) < 2)):
        return None
    c = {**bootstrap_ratio(a, b, seed=bootstrap_seed, stat=stat, paired=paired), **fields}
    if key == "speed":
        c["lost_runs"] = lost_runs(models_a, entry_a, sa) + lost_runs(models_b, entry_b, sb)
    if paired or entry_a in JUDGED_SEEDS or entry_b in JUDGED_SEEDS:
        c["seeds"] = [sorted(sa), sorted(sb)]
    return c


#: claims (a)-(c): key -> (error, statistic, thesis ratio)
HEADLINE_CLAIMS = {"speed_mean_ratio_gfnn_over_mann8": ("speed", "mean", 32.2 / 67.6),
                   "path_mean_ratio_gfnn_over_mann8": ("path", "mean", 8.8 / 8.4),
                   "speed_seed_sd_ratio_gfnn_over_mann8": ("speed", "sd", 1.4 / 13.9)}


def headline_claims(gfnn_models: dict, mann_models: dict, bootstrap_seed: int = 0) -> dict[str, dict]:
    """Claims (a)-(c)'s ratios, GFNN cubic 3x3 (from ``gfnn_models``) over MANN 8 (from
    ``mann_models``; the same dict for the headline, another setting's for the secondary), unjudged."""
    out = {}
    for k, (key, stat, thesis) in HEADLINE_CLAIMS.items():
        c = ratio_claim(gfnn_models, "gfnn_cubic_3x3", mann_models, "mann8", key, stat, bootstrap_seed,
                        thesis=thesis)
        if c is not None:
            out[k] = c
    return out


#: our entries (no thesis number), judged by the same rules against a MANN baseline and a GFNN
#: one: (claim tag, entry, label, (MANN entry, tag, label), (GFNN entry, tag, label)). The
#: fitted-axes GFNN (amendment 2026-12-13 18:38), the speed-dependent direction envelope
#: (21:11) and the envelope on mirrored `dog` takes against MANN 8 on the same takes (21:57);
#: the L2 entries (2026-12-14 03:20), the pruned grid (03:45), grid smoothness (2026-12-20 08:39;
#: 100 times stronger: 11:34).
OUR_ENTRIES = (
    ("fit", "gfnn_cubic_3x3_fit", "GFNN fitted axes",
     ("mann8", "mann8", "MANN 8"), ("gfnn_cubic_3x3", "cubic", "the thesis's axes")),
    ("env", "gfnn_cubic_3x3_env", "GFNN direction envelope",
     ("mann8", "mann8", "MANN 8"), ("gfnn_cubic_3x3", "cubic", "the thesis's axes")),
    ("envmirror", "gfnn_cubic_3x3_env_mirror", "GFNN direction envelope, mirrored data",
     ("mann8_mirror", "mann8mirror", "MANN 8 (mirrored data)"),
     ("gfnn_cubic_3x3_env", "env", "the envelope on unmirrored data")),
    ("l2x100", "gfnn_cubic_3x3_l2x100", "GFNN L2 100",
     ("mann8_l2x100", "mann8l2x100", "MANN 8 (L2 100)"), ("gfnn_cubic_3x3", "cubic", "L2 1 (the thesis's)")),
    ("pruned", "gfnn_cubic_3x3_pruned", "GFNN pruned",
     ("mann8", "mann8", "MANN 8"), ("gfnn_cubic_3x3", "cubic", "unpruned (same seeds)")),
    ("smooth", "gfnn_cubic_3x3_smooth", "GFNN grid smoothness",
     ("mann8", "mann8", "MANN 8"), ("gfnn_cubic_3x3", "cubic", "no smoothness (the thesis's)")),
    ("smooth1e4", "gfnn_cubic_3x3_smooth1e4", "GFNN grid smoothness 1e4",
     ("mann8", "mann8", "MANN 8"), ("gfnn_cubic_3x3", "cubic", "no smoothness (the thesis's)")),
)
#: our entries whose pre-registered prediction is about free control (amendments 2026-12-14
#: 03:20, 03:45, 2026-12-20 08:39, 11:34): (claim tag, entry, label, (GFNN reference entry, tag, label)); judged on the mean
#: rejected frames per 10-minute free rollout, ratio below 1
FREE_CONTROL_CLAIMS = (
    ("l2x100", "gfnn_cubic_3x3_l2x100", "GFNN L2 100", ("gfnn_cubic_3x3", "cubic", "L2 1 (the thesis's)")),
    ("pruned", "gfnn_cubic_3x3_pruned", "GFNN pruned", ("gfnn_cubic_3x3", "cubic", "unpruned (same seeds)")),
    ("smooth", "gfnn_cubic_3x3_smooth", "GFNN grid smoothness",
     ("gfnn_cubic_3x3", "cubic", "no smoothness (the thesis's)")),
    ("smooth1e4", "gfnn_cubic_3x3_smooth1e4", "GFNN grid smoothness 1e4",
     ("gfnn_cubic_3x3", "cubic", "no smoothness (the thesis's)")),
)


def extra_claims(models: dict, bootstrap_seed: int = 0) -> dict[str, dict]:
    """Claims (d) and (e): restructuring, and linear bakes against cubic."""
    out: dict[str, dict] = {}

    def add(name, ea, eb, rule, thesis, claim, key="speed", stat="mean", min_seeds=2, paired=None, **extra):
        # an entry derived from the other's runs (the pruned grids) is compared seed by seed
        if paired is None:
            paired = ea in ENTRY_DERIVED and eb == "gfnn_cubic_3x3"
        c = ratio_claim(models, ea, models, eb, key, stat, bootstrap_seed, paired, thesis=thesis, rule=rule,
                        claim=claim, min_seeds=min_seeds, entries=[ea, eb], **extra)
        if c is not None:
            out[name] = c

    T = THESIS_TABLE_4_2
    add("speed_mean_ratio_gfnn_restruct_over_norestruct", "gfnn_cubic_3x3", "gfnn_cubic_3x3_norestruct", "below1",
        T["gfnn_cubic_3x3"]["speed"][1] / T["gfnn_cubic_3x3_norestruct"]["speed"][1], "d: restructuring helps GFNN")
    add("speed_mean_ratio_mann8_restruct_over_mann8", "mann8_restruct", "mann8",
        "above1", T["mann8_restruct"]["speed"][1] / T["mann8"]["speed"][1], "d: restructuring hurts MANN 8")
    for n in (3, 5, 7, 9, 11):
        add(f"speed_mean_ratio_linear{n}_over_cubic", f"gfnn_linear_{n}", "gfnn_cubic_3x3", "above1",
            T[f"gfnn_linear_{n}"]["speed"][1] / T["gfnn_cubic_3x3"]["speed"][1], f"e: linear {n}x{n} worse than cubic")
    add("speed_mean_ratio_linear11_over_linear3", "gfnn_linear_11", "gfnn_linear_3",
        "below1", T["gfnn_linear_11"]["speed"][1] / T["gfnn_linear_3"]["speed"][1], "e: linear improves with the grid")
    for n in (3, 5, 7, 9, 11):  # each bake against the cubic model it was baked from: not a registered rule
        add(f"speed_mean_ratio_linear{n}_over_cubic_paired", f"gfnn_linear_{n}", "gfnn_cubic_3x3", "above1",
            T[f"gfnn_linear_{n}"]["speed"][1] / T["gfnn_cubic_3x3"]["speed"][1],
            f"e, paired (descriptive): linear {n}x{n} over the cubic it was baked from, same seeds",
            paired=True, descriptive=True)
    for tag, entry, label, (mann, m_tag, m_label), (gfnn, g_tag, g_label) in OUR_ENTRIES:
        add(f"speed_mean_ratio_{tag}_over_{m_tag}", entry, mann, "below1", None,
            f"ours: {label} lower mean speed error than {m_label}")
        add(f"path_mean_ratio_{tag}_over_{m_tag}", entry, mann, "within", None,
            f"ours: {label} similar mean path error to {m_label} (ratio in [0.8, 1.25])", key="path")
        add(f"speed_seed_sd_ratio_{tag}_over_{m_tag}", entry, mann, "below1", None,
            f"ours: {label} less seed-sensitive than {m_label} (sd of mean speed error)", stat="sd", min_seeds=3)
        add(f"speed_mean_ratio_{tag}_over_{g_tag}", entry, gfnn, "below1",
            None, f"ours: {label} lower mean speed error than {g_label}")
        add(f"path_mean_ratio_{tag}_over_{g_tag}", entry, gfnn, "below1", None,
            f"ours: {label} lower mean path error than {g_label}", key="path")
    for tag, entry, label, (gfnn, g_tag, g_label) in FREE_CONTROL_CLAIMS:
        add(f"free_rejected_ratio_{tag}_over_{g_tag}", entry, gfnn, "below1", None,
            f"ours: {label} fewer rejected frames in free rollouts than {g_label}", key="free_rejected")
    return out


RULES = {  # claim key -> (rule, label, minimum seeds per model)
    "speed_mean_ratio_gfnn_over_mann8": ("below1", "a: GFNN cubic lower mean speed error than MANN 8", 2),
    "path_mean_ratio_gfnn_over_mann8": ("within", "b: similar mean path error (ratio in [0.8, 1.25])", 2),
    "speed_seed_sd_ratio_gfnn_over_mann8": ("below1", "c: GFNN less seed-sensitive (sd of mean speed error)", 3),
}
E_PARTS = [f"speed_mean_ratio_linear{n}_over_cubic" for n in (3, 5, 7, 9, 11)] + \
    ["speed_mean_ratio_linear11_over_linear3"]


def clamped_claims(clamped_models: dict, models: dict, bootstrap_seed: int = 0) -> dict[str, dict]:
    """Claims (a)-(c)'s ratios with GFNN cubic evaluated in the ``clamped`` setting against
    MANN 8 in the headline setting (amendment 2026-12-13 18:12; secondary, labelled)."""
    out = judge(headline_claims(clamped_models, models, bootstrap_seed))
    for c in out.values():
        c["claim"] = ("clamped " + c["claim"]).replace("GFNN cubic", "GFNN cubic (clamped)").replace(
            "GFNN less", "GFNN (clamped) less")
    return out


def judge(claims: dict[str, dict]) -> dict[str, dict]:
    """Add ``rule``, ``claim`` and ``verdict`` to every claim, ``size_matched`` to a
    reproduced (a), and the combined verdict of claim (e) (protocol amendments)."""
    for k, c in claims.items():
        rule, label, n_min = RULES.get(k, (c.get("rule"), c.get("claim"), c.get("min_seeds", 2)))
        c["rule"], c["claim"], c["min_seeds"] = rule, label, n_min
        c["verdict"] = verdict(c["ci95"], rule, c["n_a"], c["n_b"], min_seeds=n_min)
        if c.get("descriptive"):  # a reading beside the registered claims: its interval, no verdict
            c["verdict"] = DESCRIPTIVE
            continue
        if c.get("lost_runs"):  # set on speed claims only: a dog that lost the path, at any seed count
            c["verdict"] = NOT_INTERPRETABLE
        if k == "speed_mean_ratio_gfnn_over_mann8" and c["verdict"] == "reproduced":
            c["size_matched"] = bool(c["ci95"][0] <= 32.2 / 67.6 <= c["ci95"][1])
    parts = [claims[k]["verdict"] if k in claims else "insufficient seeds" for k in E_PARTS]
    if any(k in claims for k in E_PARTS):
        if "not reproduced" in parts:
            v = "not reproduced"
        elif NOT_INTERPRETABLE in parts:
            v = NOT_INTERPRETABLE
        elif all(p == "reproduced" for p in parts):
            v = "reproduced"
        elif "insufficient seeds" in parts:
            v = "insufficient seeds"
        else:
            v = "inconclusive"
        claims["e_combined"] = {"claim": "e (combined): every linear bake worse than cubic, 11x11 better than 3x3",
                                "parts": dict(zip(E_PARTS, parts)), "verdict": v, "ratio": None,
                                "ci95": [None, None], "n_a": None, "n_b": None, "thesis": None}
    return claims
