"""Gait table of the procedural dog: footfall phases, duty factors, stride frequency.

Thesis §4.2 (fig. 4-1 footfall patterns, after Coros et al. 2011). Numbers are fitted to
the real dog (``../shared/data/dog/stats/gait_stats.md`` §2):

* phase offsets are Hildebrand touchdown phases relative to the left hind foot (LH = 0),
  feet ordered ``LF, RF, LH, RH``;
* duty factors (fraction of the stride a foot is down) are per girdle (fore, hind);
* stride frequency is the robust (Theil-Sen) fit ``f = a + b v`` (v in m/s) of the real
  strides of that gait;
* the slow symmetric gait is a continuum from a 4-beat lateral-sequence walk to a pace:
  the walk's limb phase LP (fore touchdown lag after the same-side hind) falls with speed
  (real: LP ~ 0.21 - 0.12 v), the pace has LP ~ 0.07.

Canter and gallop are asymmetric; each has a left and a right lead (mirror images).
All functions are vectorised over frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Gait", "GAITS", "GAIT_NAMES", "LABEL_NAMES", "gait_index", "mirror_offsets",
           "gait_offsets", "gait_duty", "gait_frequency"]


@dataclass(frozen=True)
class Gait:
    """One gait. Speeds in cm/s, amplitudes in cm and degrees."""

    name: str                     # internal name (``canter_r`` ...)
    label: str                    # label name (``canter``)
    offsets: tuple[float, float, float, float]   # touchdown phase LF, RF, LH, RH
    duty_fore: float
    duty_hind: float
    freq_a: float                 # stride frequency f = a + b * v[m/s] (Hz)
    freq_b: float
    speed_range: tuple[float, float]   # where the gait is chosen (cm/s)
    keep_range: tuple[float, float]    # where it is kept once chosen (hysteresis)
    duty_slope: float = 0.0       # duty change per m/s above speed_range[0]
    lp_slope: float = 0.0         # walk: LP change per m/s (applied to fore offsets)
    drop_cm: float = 0.0          # trunk lowered this much
    bob1_cm: float = 0.0          # Hips vertical oscillation at 1x / 2x stride frequency
    bob2_cm: float = 0.0
    sway_cm: float = 0.0          # lateral sway at 1x
    pitch_deg: float = 0.0        # trunk pitch oscillation
    pelvis_roll_deg: float = 0.0
    shoulder_roll_deg: float = 0.0
    head_pitch_deg: float = 0.0   # stride-locked head nod
    head_yaw_deg: float = 0.0     # look-around amplitude (slow noise)
    tail_yaw_deg: float = 0.0     # tail wag amplitude
    tail_pitch_deg: float = 0.0
    clearance_cm: float = 0.0     # swing foot height
    spine_flex_deg: float = 0.0   # gallop spine flexion


def mirror_offsets(off: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    """Left/right mirror of a footfall pattern, re-referenced to LH = 0."""
    lf, rf, lh, rh = off
    return (float((rf - rh) % 1.0), float((lf - rh) % 1.0), 0.0, float((lh - rh) % 1.0))


_WALK = (0.25, 0.75, 0.0, 0.5)
_PACE = (0.07, 0.57, 0.0, 0.5)
_TROT = (0.47, 0.97, 0.0, 0.5)
_CANTER_L = (0.30, 0.02, 0.0, 0.72)    # RH, then LH+RF (diagonal), then LF (lead)
_GALLOP_L = (0.23, 0.38, 0.0, 0.82)    # rotary: RH -> LH -> LF -> RF (real dog)

_CANTER = dict(duty_slope=-0.05, drop_cm=1.5, bob1_cm=3.6, bob2_cm=0.6, sway_cm=1.2,
               pitch_deg=5.0, pelvis_roll_deg=7.4, shoulder_roll_deg=9.3, head_pitch_deg=5.0,
               head_yaw_deg=17.0, tail_yaw_deg=52.0, tail_pitch_deg=15.0, clearance_cm=10.0,
               spine_flex_deg=6.0)
_GALLOP = dict(duty_slope=-0.04, drop_cm=2.0, bob1_cm=4.6, bob2_cm=0.8, sway_cm=1.25,
               pitch_deg=4.8, pelvis_roll_deg=7.4, shoulder_roll_deg=9.0, head_pitch_deg=4.5,
               head_yaw_deg=17.0, tail_yaw_deg=52.0, tail_pitch_deg=16.0, clearance_cm=12.0,
               spine_flex_deg=9.0)

GAITS: tuple[Gait, ...] = (
    Gait("idle", "idle", _WALK, 1.0, 1.0, 0.0, 0.0, (0.0, 6.0), (0.0, 12.0),
         head_yaw_deg=25.0, tail_yaw_deg=35.0, tail_pitch_deg=8.0, head_pitch_deg=2.0),
    Gait("walk", "walk", _WALK, 0.60, 0.57, 0.82, 0.57, (25.0, 100.0), (0.0, 120.0),
         duty_slope=-0.06, lp_slope=-0.09, bob1_cm=0.35, bob2_cm=0.4, sway_cm=3.3,
         pitch_deg=5.0, pelvis_roll_deg=6.5, shoulder_roll_deg=3.5, head_pitch_deg=9.0,
         head_yaw_deg=36.0, tail_yaw_deg=78.0, tail_pitch_deg=16.0, clearance_cm=6.0),
    Gait("pace", "pace", _PACE, 0.55, 0.50, 0.68, 0.80, (50.0, 145.0), (40.0, 155.0),
         duty_slope=-0.06, drop_cm=0.5, bob1_cm=0.25, bob2_cm=0.25, sway_cm=2.4,
         pitch_deg=5.6, pelvis_roll_deg=6.0, shoulder_roll_deg=2.8, head_pitch_deg=6.3,
         head_yaw_deg=32.0, tail_yaw_deg=68.0, tail_pitch_deg=12.0, clearance_cm=6.0),
    Gait("trot", "trot", _TROT, 0.44, 0.36, 0.66, 0.70, (145.0, 225.0), (135.0, 232.0),
         duty_slope=-0.06, drop_cm=1.5, bob1_cm=0.35, bob2_cm=2.2, sway_cm=1.8,
         pitch_deg=3.1, pelvis_roll_deg=12.0, shoulder_roll_deg=6.8, head_pitch_deg=4.1,
         head_yaw_deg=15.0, tail_yaw_deg=43.0, tail_pitch_deg=6.0, clearance_cm=9.0),
    Gait("canter_l", "canter", _CANTER_L, 0.40, 0.35, 1.99, 0.07, (140.0, 250.0),
         (130.0, 270.0), **_CANTER),
    Gait("canter_r", "canter", mirror_offsets(_CANTER_L), 0.40, 0.35, 1.99, 0.07,
         (140.0, 250.0), (130.0, 270.0), **_CANTER),
    Gait("gallop_l", "gallop", _GALLOP_L, 0.38, 0.33, 1.99, 0.07, (250.0, 420.0),
         (225.0, 430.0), **_GALLOP),
    Gait("gallop_r", "gallop", mirror_offsets(_GALLOP_L), 0.38, 0.33, 1.99, 0.07,
         (250.0, 420.0), (225.0, 430.0), **_GALLOP),
)
GAIT_NAMES: tuple[str, ...] = tuple(g.name for g in GAITS)
LABEL_NAMES: tuple[str, ...] = ("idle", "walk", "pace", "trot", "canter", "gallop")


def gait_index(name: str) -> int:
    try:
        return GAIT_NAMES.index(name)
    except ValueError:
        raise KeyError(f"unknown gait {name!r}; known: {GAIT_NAMES}") from None


def gait_offsets(g: Gait, speed: np.ndarray) -> np.ndarray:
    """Touchdown phases ``(T, 4)`` (LF, RF, LH, RH) of gait ``g`` at ``speed`` cm/s."""
    speed = np.asarray(speed, dtype=np.float64)
    off = np.broadcast_to(np.asarray(g.offsets), speed.shape + (4,)).copy()
    if g.lp_slope:
        v0 = g.speed_range[0] / 100.0
        d_lp = g.lp_slope * np.clip(speed / 100.0 - v0, 0.0, None)
        lp = np.clip(g.offsets[0] + d_lp, 0.12, 0.30)
        off[..., 0] = lp
        off[..., 1] = 0.5 + lp
    return off


def gait_duty(g: Gait, speed: np.ndarray) -> np.ndarray:
    """Intended duty factors ``(T, 4)`` of gait ``g`` at ``speed`` cm/s."""
    speed = np.asarray(speed, dtype=np.float64)
    dv = np.clip(speed - g.speed_range[0], 0.0, None) / 100.0
    fore = np.clip(g.duty_fore + g.duty_slope * dv, 0.2, 1.0)
    hind = np.clip(g.duty_hind + g.duty_slope * dv, 0.2, 1.0)
    return np.stack([fore, fore, hind, hind], axis=-1)


def gait_frequency(g: Gait, speed: np.ndarray) -> np.ndarray:
    """Stride frequency (Hz) of gait ``g`` at ``speed`` cm/s (0 for idle)."""
    speed = np.asarray(speed, dtype=np.float64)
    return g.freq_a + g.freq_b * np.clip(speed, 0.0, None) / 100.0
