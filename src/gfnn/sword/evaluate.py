"""Evaluation of the sword animation model (thesis §5.6.6, lines 3855-3948; Table 5-2).

Protocol (the thesis's): "starting from a common initial pose, and using the captured player's
sword position as input, the animation synthesis model can produce a stream of predictions
that should closely match the animation in the motion clip". Every evaluation take is rolled
out from its own first ``2 S + 1`` recorded poses (:func:`gfnn.sword.runtime.rollout`) and
each predicted frame is compared with the recording by the pose difference of eq. 5.12, in
square metres (our takes are in cm: values / 10^4). Reported:

* ``pose_difference_mean`` / ``sd`` / ``median`` / quartiles over all predicted frames, a
  histogram like fig. 5-7, and a bootstrap 95 % interval of the mean over takes;
* per bone: mean difference and its share of the total (Table 5-2: the sword tip, the
  wrists and the elbows are the bones ``SwordHilt->SwordTip``, ``*ForeArm->*Hand`` and
  ``*Arm->*ForeArm``, named by their child joint);
* ``one_step_mean``: the same metric when every input comes from the recording (teacher
  forcing), which separates the model's one-frame error from the drift of the free loop;
* ``block_rate``: among the player's strikes that would reach the character's body
  (recording: "hit" or "blocked" outcome for the recorded defender), the fraction that the
  *synthesised* defender blocks (:func:`gfnn.sword.geometry.strike_outcomes`); with it the
  recorded defender's own rate on the same strikes and that of a character frozen in its
  first pose (no reaction at all), the floor;
* ``rejected_frames``: predictions the loop rejected (non-finite or absurd).
"""

from __future__ import annotations

import numpy as np

from gfnn.sword.features import SwordSpec, build_examples
from gfnn.sword.geometry import BodyVolume, bones, pose_difference, strike_outcomes
from gfnn.sword.runtime import rollout
from gfnn.sword.take import SWORD_HILT, SWORD_TIP, SwordTake

__all__ = ["TABLE_5_2", "THESIS", "evaluate_rollouts", "bootstrap_mean", "block_outcomes", "one_step_difference"]

#: Table 5-2's bones -> our child joint names.
TABLE_5_2 = {"Sword tip": SWORD_TIP, "Left wrist": "LeftHand", "Right wrist": "RightHand",
             "Left elbow": "LeftForeArm", "Right elbow": "RightForeArm"}

#: The thesis's numbers (§5.6.6, Table 5-2): m^2, ratio in %.
THESIS = {"pose_difference_mean": 0.427, "pose_difference_sd": 0.267, "pose_difference_median": 0.361,
          "bones": {"Sword tip": (0.120, 28.1), "Left wrist": (0.036, 8.5), "Right wrist": (0.033, 7.6),
                    "Left elbow": (0.023, 5.4), "Right elbow": (0.022, 5.2)},
          "rest_of_bones_max": (0.021, 5.0)}

CM2_TO_M2 = 1e-4


def bootstrap_mean(values_per_group: list[np.ndarray], n: int = 2000, seed: int = 0) -> tuple[float, float]:
    """95 % percentile bootstrap interval of the pooled mean, resampling groups (takes)."""
    rng = np.random.default_rng(seed)
    sums = np.array([v.sum() for v in values_per_group])
    counts = np.array([v.size for v in values_per_group])
    idx = rng.integers(0, len(sums), size=(n, len(sums)))
    means = sums[idx].sum(1) / counts[idx].sum(1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return float(lo), float(hi)


def block_outcomes(take: SwordTake, positions: np.ndarray, volume: BodyVolume) -> list[str]:
    """Outcomes of ``take``'s strikes for a character whose joints are ``positions`` (T, J, 3)."""
    ih, it = take.joint(SWORD_HILT), take.joint(SWORD_TIP)
    return strike_outcomes(positions, positions[:, ih], positions[:, it], take.player_hilt, take.player_tip,
                           take.strikes, volume)


def _rate(outcomes: list[str], mask: list[bool]) -> float | None:
    sel = [o for o, m in zip(outcomes, mask) if m]
    return None if not sel else float(np.mean([o == "blocked" for o in sel]))


def one_step_difference(model, takes: list[SwordTake], spec: SwordSpec = SwordSpec()) -> np.ndarray:
    """Eq. 5.12 (m^2) of teacher-forced one-frame predictions, all frames of all takes."""
    x, y = build_examples(takes, spec)
    yp = np.asarray(model.predict(x), dtype=np.float64)
    J = spec.joints
    p, ph = y[:, :3 * J].reshape(-1, J, 3), yp[:, :3 * J].reshape(-1, J, 3)
    return pose_difference(p, ph, takes[0].skeleton.parents) * CM2_TO_M2


def evaluate_rollouts(model, takes: list[SwordTake], spec: SwordSpec = SwordSpec(), blend: float = 0.5,
                      hist_bins: np.ndarray | None = None) -> dict:
    """The metrics above for one model on evaluation ``takes`` (rolled out in batches of equal length)."""
    parents = takes[0].skeleton.parents
    names = takes[0].skeleton.names
    h = spec.history + 1
    predicted: list[np.ndarray] = [None] * len(takes)          # type: ignore[list-item]
    rejected = held = 0
    for n in sorted({t.num_frames for t in takes}):          # one batched rollout per take length
        idx = [i for i, t in enumerate(takes) if t.num_frames == n]
        res = rollout(model, [takes[i] for i in idx], spec, blend)
        rejected += int(res.rejected.sum())
        held += int(res.held_inputs.sum())
        for k, i in enumerate(idx):
            predicted[i] = res.positions[k]
    per_take_bone = [pose_difference(t.positions[h:], p[h:], parents, per_bone=True) * CM2_TO_M2
                     for t, p in zip(takes, predicted)]                     # (T', J - 1) each
    per_frame = [b.sum(-1) for b in per_take_bone]
    per_bone = np.concatenate(per_take_bone)
    flat = np.concatenate(per_frame)
    child = [names[j] for j in bones(parents)[:, 1]]
    bone_mean = per_bone.mean(0)
    total = bone_mean.sum()
    table = {label: {"joint": j, "mean": float(bone_mean[child.index(j)]),
                     "ratio_pct": float(100 * bone_mean[child.index(j)] / total)}
             for label, j in TABLE_5_2.items()}
    rest = [k for k, c in enumerate(child) if c not in TABLE_5_2.values()]
    bins = np.linspace(0.0, 2.0, 41) if hist_bins is None else hist_bins
    volume = BodyVolume.from_names(names)
    model_out, data_out, frozen_out, threat = [], [], [], []
    for b, tk in enumerate(takes):
        rec = block_outcomes(tk, tk.positions, volume)
        frozen = np.broadcast_to(tk.positions[:1], tk.positions.shape)
        data_out += rec
        model_out += block_outcomes(tk, predicted[b], volume)
        frozen_out += block_outcomes(tk, frozen, volume)
        # a strike threatens if the recorded defender had to block it or was hit by it
        threat += [o in ("blocked", "hit") for o in rec]
    one = one_step_difference(model, takes, spec)
    return {
        "pose_difference_mean": float(flat.mean()), "pose_difference_sd": float(flat.std()),
        "pose_difference_median": float(np.median(flat)),
        "pose_difference_q25": float(np.percentile(flat, 25)), "pose_difference_q75": float(np.percentile(flat, 75)),
        "pose_difference_ci95": bootstrap_mean(per_frame),
        "pose_difference_per_take": [float(v.mean()) for v in per_frame],
        "histogram": {"edges": [float(e) for e in bins],
                      "counts": np.histogram(np.clip(flat, bins[0], bins[-1]), bins)[0].tolist()},
        "bones": table,
        "rest_of_bones_max": {"mean": float(bone_mean[rest].max()), "ratio_pct": float(100 * bone_mean[rest].max() / total)},
        "one_step_mean": float(one.mean()), "one_step_median": float(np.median(one)),
        "block_rate": _rate(model_out, threat), "block_rate_recorded": _rate(data_out, threat),
        "block_rate_frozen": _rate(frozen_out, threat), "threatening_strikes": int(sum(threat)),
        "strikes": len(threat),
        "outcomes": {"model": {k: model_out.count(k) for k in ("blocked", "hit", "miss")},
                     "recorded": {k: data_out.count(k) for k in ("blocked", "hit", "miss")}},
        "rejected_frames": rejected, "held_inputs": held,
        "frames": int(flat.size), "takes": len(takes),
    }
