"""The recogniser's 12 input features per frame (thesis §5.4.3, eq. 5.2, lines 3110-3130).

With the body frame ``(p_F, r_F)`` of eq. 5.1 as origin (:mod:`gfnn.gesture.body`), the input
at frame ``t`` is ``x_t = {p_R, r_R, v_R, a_R, rho_R, theta_R, phi_R}`` (12 values) for the
right hand: its body-frame position (3, cm), rotation (4, xyzw quaternion), linear speed and
acceleration magnitudes from finite differences over ``delta = 1 / fps`` (eq. 5.2), and its
body-frame spherical coordinates (app. B, y-up reading with ``phi = atan2``, docs/motion.md:
``theta`` from the vertical, ``phi`` from forward, positive toward the player's left).

Choices the thesis leaves open:

* The hand's rotation quaternion is put on the ``w >= 0`` hemisphere (q and -q are the same
  rotation; a network must not see two codes for one pose). A hand would have to turn by
  more than 180 degrees from the body's rest orientation to cross the seam.
* ``phi`` wraps at +-pi straight *behind* the player, where a sword hand does not go.
* Speed and acceleration of the first frames use the first sample repeated (zero), like the
  streaming runtime's warm-up; a missing hand sample holds the last valid one (speed 0).

The layout is declared once, :data:`LAYOUT`; the model's normalisation, plots and exports use
its block names.
"""

from __future__ import annotations

import numpy as np

from gfnn.data.layout import FeatureLayout
from gfnn.gesture.body import TAU_THESIS, body_frame, fill_missing
from gfnn.gesture.recording import DEVICES, Recording
from gfnn.motion.quat import q_from_matrix, qmul, qconj, to_spherical

#: x_t of §5.4.3, in the thesis's order.
LAYOUT = FeatureLayout([
    ("hand_pos", 3), ("hand_rot", 4), ("hand_speed", 1), ("hand_accel", 1),
    ("hand_rho", 1), ("hand_theta", 1), ("hand_phi", 1),
])
HAND = DEVICES.index("right")
HEAD = DEVICES.index("head")


def hand_in_body(hand_pos, hand_rot, origin, frame) -> tuple[np.ndarray, np.ndarray]:
    """Hand position (cm) and rotation (xyzw, ``w >= 0``) in the body frame (batched)."""
    rel = np.einsum("...ji,...j->...i", frame, np.asarray(hand_pos) - origin)  # R^T (p - o)
    q = qmul(qconj(q_from_matrix(frame)), hand_rot)
    q = np.where(q[..., 3:4] < 0, -q, q)
    return rel, q


def features_from_body(rel: np.ndarray, q: np.ndarray, fps: float) -> np.ndarray:
    """(T, 12) features from body-frame hand positions ``rel`` (T, 3) and rotations ``q``."""
    prev = np.concatenate([rel[:1], rel[:-1]])
    prev2 = np.concatenate([rel[:1], rel[:1], rel[:-2]])[: len(rel)]
    speed = np.linalg.norm(rel - prev, axis=-1) * fps
    accel = np.linalg.norm(rel - 2 * prev + prev2, axis=-1) * fps * fps
    sph = to_spherical(rel)
    return np.concatenate([rel, q, speed[:, None], accel[:, None], sph], axis=-1)


def recording_features(rec: Recording, tau: float = TAU_THESIS, rotation: str = "yaw") -> np.ndarray:
    """(T, 12) float32 features of a whole take (offline twin of the streaming runtime)."""
    origin, frame = body_frame(rec.positions[:, HEAD], rec.rotations[:, HEAD], rec.valid[:, HEAD],
                               fps=rec.fps, tau=tau, rotation=rotation)
    ok = rec.valid[:, HAND]
    pos = fill_missing(rec.positions[:, HAND], ok)
    rot = fill_missing(rec.rotations[:, HAND], ok)
    if not ok.any():
        rot[:, 3] = 1.0
    rel, q = hand_in_body(pos, rot, origin, frame)
    return features_from_body(rel, q, rec.fps).astype(np.float32)
