"""The recogniser's 12 input features per frame (thesis §5.4.3, eq. 5.2, lines 3110-3130).

With the body frame ``(p_F, r_F)`` of eq. 5.1 as origin (:mod:`gfnn.gesture.body`), the input
at frame ``t`` is ``x_t = {p_R, r_R, v_R, a_R, rho_R, theta_R, phi_R}`` (12 values) for the
right hand: its body-frame position (3, cm), rotation (4, xyzw quaternion), linear speed and
acceleration magnitudes from finite differences over ``delta = 1 / fps`` (eq. 5.2), and its
body-frame spherical coordinates (app. B, y-up reading with ``phi = atan2``, docs/motion.md:
``theta`` from the vertical, ``phi`` from forward, positive toward the player's left).

Choices the thesis leaves open:

* The hand's rotation is expressed relative to a **reference hand rotation** ``q_ref`` (in
  the body frame) and put on the ``w >= 0`` hemisphere (q and -q are the same rotation; a
  network must not see two codes for one pose). The code jumps from q to -q where the
  rotation from ``q_ref`` reaches 180 degrees, so ``q_ref`` is the training data's mean
  hand rotation (:func:`reference_rotation`, Markley's mean via scipy): the seam then lies
  as far from the poses players use as it can, whatever axes the controller reports. The
  model file stores ``q_ref``; :func:`seam_fraction` measures how often frames come near
  the seam.
* ``phi`` wraps at +-pi straight *behind* the player, where a sword hand does not go.
* Speed and acceleration of the first frames use the first sample repeated (zero), like the
  streaming runtime's warm-up; a missing hand sample holds the last valid one in the scene
  frame (its body-frame speed is then only the body frame's own drift).

The layout is declared once, :data:`LAYOUT`; the model's normalisation, plots and exports use
its block names.
"""

from __future__ import annotations

import numpy as np

from gfnn.data.layout import FeatureLayout
from gfnn.gesture.body import TAU_THESIS, body_frame, fill_missing
from gfnn.gesture.recording import DEVICES, Recording
from gfnn.motion.quat import q_from_matrix, qconj, qmul, to_spherical

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])

#: x_t of §5.4.3, in the thesis's order.
LAYOUT = FeatureLayout([
    ("hand_pos", 3), ("hand_rot", 4), ("hand_speed", 1), ("hand_accel", 1),
    ("hand_rho", 1), ("hand_theta", 1), ("hand_phi", 1),
])
HAND = DEVICES.index("right")
HEAD = DEVICES.index("head")


def hand_in_body(hand_pos, hand_rot, origin, frame, q_ref=IDENTITY) -> tuple[np.ndarray, np.ndarray]:
    """Hand position (cm) and rotation (xyzw, ``w >= 0``, relative to ``q_ref``) in the body
    frame (batched): ``R_F^T (p - p_F)`` and ``q_ref^-1 q_F^-1 q``."""
    rel = np.einsum("...ji,...j->...i", frame, np.asarray(hand_pos) - origin)  # R^T (p - o)
    q = qmul(qconj(np.asarray(q_ref, dtype=np.float64)), qmul(qconj(q_from_matrix(frame)), hand_rot))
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


def recording_features(rec: Recording, tau: float = TAU_THESIS, rotation: str = "yaw",
                       q_ref=IDENTITY) -> np.ndarray:
    """(T, 12) float32 features of a whole take (offline twin of the streaming runtime)."""
    origin, frame = body_frame(rec.positions[:, HEAD], rec.rotations[:, HEAD], rec.valid[:, HEAD],
                               fps=rec.fps, tau=tau, rotation=rotation)
    ok = rec.valid[:, HAND]
    pos = fill_missing(rec.positions[:, HAND], ok)
    rot = fill_missing(rec.rotations[:, HAND], ok)
    if not ok.any():
        rot[:, 3] = 1.0
    rel, q = hand_in_body(pos, rot, origin, frame, q_ref)
    return features_from_body(rel, q, rec.fps).astype(np.float32)


def reference_rotation(recs: list[Recording], tau: float = TAU_THESIS, rotation: str = "yaw",
                       max_frames: int = 200_000) -> np.ndarray:
    """Mean right-hand rotation in the body frame over ``recs`` (xyzw, ``w >= 0``)."""
    from scipy.spatial.transform import Rotation

    qs = np.concatenate([recording_features(r, tau, rotation)[:, LAYOUT.slice("hand_rot")] for r in recs])
    step = max(1, len(qs) // max_frames)
    q = Rotation.from_quat(qs[::step].astype(np.float64)).mean().as_quat()
    return q if q[3] >= 0 else -q


def seam_fraction(feats: np.ndarray, margin: float = 0.1) -> float:
    """Share of frames whose hand quaternion has ``w < margin`` (within ~``2 asin(margin)``
    of the 180-degree seam where the ``w >= 0`` code jumps)."""
    return float(np.mean(feats[:, LAYOUT.slice("hand_rot")][:, 3] < margin))
