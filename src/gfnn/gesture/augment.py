"""Synthetic data augmentation of tracked takes (thesis §5.4.3, lines 3040-3056).

The four perturbations of the thesis, each drawn once per augmented copy of a take:

* body size: positions scaled by ``k_S ~ U(0.85, 1.15)``;
* execution: a low-frequency sinusoid of amplitude ``A_P ~ U(0, 10)`` (cm) and frequency
  ``f_P ~ U(0, 1)`` (Hz) added to the hand trajectories;
* articulation: a sinusoidal rotation of amplitude ``A_R ~ U(0, pi/12)`` and frequency
  ``f_R ~ U(0, 1)`` applied to the orientations of head and hands;
* speed: time scaled by ``k_T ~ U(0.85, 1.15)``.

Readings (the thesis gives only the ranges):

* Sizes scale about the point on the floor under the player's (smoothed) head, so the player
  grows or shrinks where they stand instead of moving away from the scene origin.
* Both hands grip one sword, so they share one position sinusoid (a random 3-D direction and
  phase) and one rotation sinusoid (a random axis, applied in each hand's local frame); the
  head gets its own rotation sinusoid. Perturbing the hands independently would pull the
  grip apart.
* Time scaling resamples the take: positions linearly, rotations by Slerp, validity and labels
  from the nearest frame; progress is recomputed linearly over each resampled gesture, so it
  stays exactly the button-delimited linear ramp of §5.4.2.

Augmented copies are made of training takes only, never of evaluation takes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gfnn.gesture.body import body_frame
from gfnn.gesture.recording import DEVICES, Recording, ramps
from gfnn.motion.quat import q_from_axis_angle, qmul, qnormalize, qslerp

HEAD = DEVICES.index("head")
HANDS = [DEVICES.index("left"), DEVICES.index("right")]


@dataclass(frozen=True)
class AugmentConfig:
    """Ranges of the four perturbations (thesis defaults) and the copies per take."""

    scale: tuple[float, float] = (0.85, 1.15)
    pos_amplitude: tuple[float, float] = (0.0, 10.0)  # cm
    pos_frequency: tuple[float, float] = (0.0, 1.0)  # Hz
    rot_amplitude: tuple[float, float] = (0.0, float(np.pi / 12))  # rad
    rot_frequency: tuple[float, float] = (0.0, 1.0)  # Hz
    time_scale: tuple[float, float] = (0.85, 1.15)
    copies: int = 6  # "up to six new examples per frame of data" (line 3259)

    def __post_init__(self) -> None:
        for name in ("scale", "pos_amplitude", "pos_frequency", "rot_amplitude", "rot_frequency", "time_scale"):
            lo, hi = getattr(self, name)
            if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
                raise ValueError(f"AugmentConfig.{name}: need a finite range lo <= hi, got {(lo, hi)}")
        if self.scale[0] <= 0 or self.time_scale[0] <= 0:
            raise ValueError("AugmentConfig: scale and time_scale must be positive")
        if self.copies < 0:
            raise ValueError(f"AugmentConfig.copies must be >= 0, got {self.copies}")


def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _sinusoid(rng, t, amp_range, freq_range) -> np.ndarray:
    amp, freq, phase = rng.uniform(*amp_range), rng.uniform(*freq_range), rng.uniform(0, 2 * np.pi)
    return amp * np.sin(2 * np.pi * freq * t + phase)


def augment(rec: Recording, rng: np.random.Generator, cfg: AugmentConfig = AugmentConfig()) -> Recording:
    """One randomly perturbed copy of ``rec`` (all four perturbations, §5.4.3)."""
    t = np.arange(len(rec)) / rec.fps
    pos = rec.positions.copy()
    rot = rec.rotations.copy()
    # 1. body size, about the floor under the smoothed head
    k_s = rng.uniform(*cfg.scale)
    origin, _ = body_frame(pos[:, HEAD], rot[:, HEAD], rec.valid[:, HEAD], fps=rec.fps)
    anchor = origin * np.array([1.0, 0.0, 1.0])
    pos = anchor[:, None] + k_s * (pos - anchor[:, None])
    # 2. one position sinusoid for both hands
    pos[:, HANDS] += (_sinusoid(rng, t, cfg.pos_amplitude, cfg.pos_frequency)[:, None] * _unit(rng))[:, None]
    # 3. rotation sinusoids: one for the head, one shared by the hands (local frames)
    for devices in ([HEAD], HANDS):
        ang = _sinusoid(rng, t, cfg.rot_amplitude, cfg.rot_frequency)
        dq = q_from_axis_angle(np.broadcast_to(_unit(rng), (len(t), 3)), ang)
        rot[:, devices] = qmul(rot[:, devices], dq[:, None])
    # 4. time scale
    k_t = rng.uniform(*cfg.time_scale)
    out = time_scale(Recording(pos, qnormalize(rot), rec.labels, rec.progress, fps=rec.fps,
                               valid=rec.valid, name=rec.name, meta=rec.meta), k_t)
    out.meta = {**rec.meta, "augmented": {"scale": k_s, "time_scale": k_t}}
    return out


def time_scale(rec: Recording, k: float) -> Recording:
    """``rec`` played ``k`` times as fast (``k > 1`` shortens it), resampled at ``rec.fps``."""
    if not k > 0:
        raise ValueError(f"time scale must be positive, got {k}")
    n = len(rec)
    m = max(1, int(np.floor((n - 1) / k)) + 1)
    src = np.minimum(np.arange(m) * k, n - 1)
    i0 = np.floor(src).astype(int)
    i1 = np.minimum(i0 + 1, n - 1)
    w = src - i0
    near = np.where(w < 0.5, i0, i1)
    valid = rec.valid[i0] & rec.valid[i1]
    p = np.where(valid[..., None], rec.positions[i0] * (1 - w)[:, None, None]
                 + rec.positions[i1] * w[:, None, None], np.nan)
    q0 = np.where(valid[..., None], rec.rotations[i0], [0.0, 0.0, 0.0, 1.0])
    q1 = np.where(valid[..., None], rec.rotations[i1], [0.0, 0.0, 0.0, 1.0])
    q = np.where(valid[..., None], qslerp(q0, q1, np.broadcast_to(w[:, None], valid.shape)), np.nan)
    labels = rec.labels[near]
    # progress: a fresh linear ramp over each resampled gesture (runs split where progress restarts)
    prog = ramps(labels, rec.progress[near])
    return Recording(p, q, labels, prog, fps=rec.fps, valid=valid, name=rec.name, meta=dict(rec.meta))


def augment_all(recs: list[Recording], seed: int, cfg: AugmentConfig = AugmentConfig()) -> list[Recording]:
    """The originals followed by ``cfg.copies`` perturbed copies of each (deterministic)."""
    out = list(recs)
    for i, r in enumerate(recs):
        rng = np.random.default_rng([seed, i])
        out.extend(augment(r, rng, cfg) for _ in range(cfg.copies))
    return out
