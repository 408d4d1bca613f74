"""The autoregressive defence animation loop (thesis §5.6.3, lines 3768-3770), numpy only.

"The output of the model is then used to compute the input vector for the next frame,
completing the autoregressive animation synthesis loop." Per frame ``t`` the loop

1. takes the player's sword sample (hilt, tip) at ``t``: a missing (NaN), non-finite or
   absurd sample (a coordinate beyond ``max_abs_cm``) is replaced by the last good one (held);
   before any good sample the sword rests at ``rest_hilt``/``rest_tip`` (far in front);
2. builds ``x^t`` (:func:`gfnn.sword.features.input_vector`) from the character's own last
   ``2 S + 1`` predicted poses and the player's last ``2 S + 1`` samples;
3. predicts ``y^t`` with the numpy runtime (:mod:`gfnn.runtime`; GFNN gamma eq. 5.10 inside);
4. reconstructs the next pose: joint positions ``blend * p^{t+1} + (1 - blend) * (p^t + v^{t+1})``
   (the predicted positions blended with the integrated predicted velocities, as the PFNN and
   MANN runtimes do; the thesis only says the pose "is reconstructed"; ``blend = 0.5``), joint
   rotations from the 6-D output by Gram-Schmidt (eq. B.5);
5. a non-finite prediction, or one with a joint beyond ``max_abs_cm``, is rejected: the
   previous pose is held (zero velocity) and the rejection counted (``rejected``), so the
   loop never emits a NaN pose.

:class:`SwordAnimator` runs one character (streaming, ``step``); :func:`rollout` runs the
evaluation protocol of §5.6.6 ("starting from a common initial pose, and using the captured
player's sword position as input") on several takes at once (one batch row per take).
"""

from __future__ import annotations

import logging

import numpy as np

from gfnn.motion import quat as Q
from gfnn.sword.features import CHEST, SwordSpec, input_vector, output_layout
from gfnn.sword.take import SWORD_HILT, SWORD_TIP, SwordTake, check_take_rate

__all__ = ["SwordAnimator", "rollout", "RolloutResult", "REST_HILT", "REST_TIP"]

#: Where the player's sword rests before its first good sample (far in front, character frame, cm).
REST_HILT, REST_TIP = (0.0, 100.0, 250.0), (0.0, 160.0, 200.0)

log = logging.getLogger("gfnn.sword")


class _Loop:
    """Batched state of ``B`` characters (rows)."""

    def __init__(self, model, names, init_positions, spec: SwordSpec, blend: float, max_abs_cm: float,
                 rest_hilt, rest_tip):
        self.model, self.spec = model, spec
        self.blend, self.max_abs = float(blend), float(max_abs_cm)
        if not 0.0 <= self.blend <= 1.0:
            raise ValueError(f"blend must lie in [0, 1], got {blend}")
        names = list(names)
        self.i_hilt, self.i_tip, self.i_chest = names.index(SWORD_HILT), names.index(SWORD_TIP), names.index(CHEST)
        h = spec.history + 1
        p = np.asarray(init_positions, dtype=np.float64)
        if p.ndim != 4 or p.shape[1] != h or p.shape[2] != spec.joints or p.shape[3] != 3:
            raise ValueError(f"init_positions must have shape (B, {h}, {spec.joints}, 3), got {p.shape}")
        if not np.isfinite(p).all():
            raise ValueError("init_positions must be finite")
        self.B = p.shape[0]
        self.pos = p.copy()                                         # (B, 2S + 1, J, 3), oldest first
        rest = np.stack([np.asarray(rest_hilt, float), np.asarray(rest_tip, float)])
        self.last_good = np.broadcast_to(rest, (self.B, 2, 3)).copy()
        self.player = np.broadcast_to(rest, (self.B, h, 2, 3)).copy()
        self.started = np.zeros(self.B, bool)
        lay = output_layout(spec)
        self.s_pos, self.s_vel, self.s_rot = lay.slice("joint_pos"), lay.slice("joint_vel"), lay.slice("joint_rot")
        self.rejected = np.zeros(self.B, np.int64)
        self.held_inputs = np.zeros(self.B, np.int64)
        self.last_rot = Q.identity((self.B, spec.joints))

    def _as_points(self, a) -> np.ndarray:
        """(B, 3) from a tracked point; a dropped sample (None) or one of another size is missing (NaN)."""
        if a is None:
            return np.full((self.B, 3), np.nan)
        try:
            v = np.asarray(a, dtype=np.float64)
        except (TypeError, ValueError):
            return np.full((self.B, 3), np.nan)
        return v.reshape(self.B, 3) if v.size == self.B * 3 else np.full((self.B, 3), np.nan)

    def _player_sample(self, hilt, tip):
        s = np.stack([self._as_points(hilt), self._as_points(tip)], 1)
        good = np.isfinite(s).all((1, 2)) & (np.abs(np.nan_to_num(s, nan=0.0)) <= self.max_abs).all((1, 2))
        self.held_inputs += ~good
        self.last_good[good] = s[good]
        if not self.started.all() and good.any():
            # the first good sample also fills the history (no sweep in from the rest pose)
            first = good & ~self.started
            self.player[first] = s[first][:, None]
        self.started |= good
        self.player = np.concatenate([self.player[:, 1:], self.last_good[:, None]], 1)

    def step(self, hilt, tip):
        self._player_sample(hilt, tip)
        S = self.spec.step
        k = [0, S, 2 * S]
        pos = self.pos
        x = input_vector(pos[:, k, self.i_hilt], pos[:, k, self.i_tip], self.player[:, k, 0], self.player[:, k, 1],
                         pos[:, -1], pos[:, -2], pos[:, -1, self.i_chest])
        y = np.asarray(self.model.predict(x.astype(np.float32)), dtype=np.float64)
        J = self.spec.joints
        p_pred = y[:, self.s_pos].reshape(self.B, J, 3)
        v_pred = y[:, self.s_vel].reshape(self.B, J, 3)
        new = self.blend * p_pred + (1.0 - self.blend) * (pos[:, -1] + v_pred)
        rot = Q.q_from_6d(y[:, self.s_rot].reshape(self.B, J, 6))
        bad = ~(np.isfinite(new).all((1, 2)) & np.isfinite(rot).all((1, 2))) | (np.abs(np.nan_to_num(new)) > self.max_abs).any((1, 2))
        if bad.any():
            self.rejected += bad
            new[bad] = pos[bad, -1]
            rot[bad] = self.last_rot[bad]
        self.last_rot = rot
        self.pos = np.concatenate([pos[:, 1:], new[:, None]], 1)
        return new, rot


def check_sword_runtime(rt, spec: SwordSpec = SwordSpec(), joints=None) -> None:
    """``ValueError`` saying what is wrong when ``rt`` (a :class:`gfnn.runtime.RuntimeModel`) cannot
    drive :class:`SwordAnimator`: the feature sizes of ``spec`` (§5.6.3: 197 -> 300 for the
    thesis's character), for a grid model a built-in grid coordinate (eq. 5.10), and, given
    ``joints`` (the character's joint names), the skeleton the model was trained on (recorded
    in its file by ``gfnn sword train``; a file without the record is not checked)."""
    from gfnn.sword.features import input_layout, sword_meta

    trained = sword_meta(rt).get("joints")
    if joints is not None and trained and list(trained) != list(joints):
        diff = [f"{a} vs {b}" for a, b in zip(trained, joints) if a != b][:3]
        raise ValueError(f"the defence model was trained on another skeleton ({len(trained)} joints against the "
                         f"character's {len(joints)}{'; ' + ', '.join(diff) if diff else ''}{'...' if len(diff) == 3 else ''}"
                         "; the model's vs the character's): this character needs a "
                         "model trained on its own skeleton (e.g. `gfnn sword generate` takes for the fight's fighter)")
    n_in, n_out = input_layout(spec).size, output_layout(spec).size
    got = (getattr(rt, "in_features", None), getattr(rt, "out_features", None))
    if got != (n_in, n_out):
        raise ValueError(f"not a defence model: it maps {got[0]} -> {got[1]} features, the sword fight's "
                         f"defence model maps {n_in} -> {n_out} (train one with `gfnn sword train`)")
    gamma = getattr(rt, "gamma_fn", None)
    if getattr(rt, "kind", None) == "gfnn" and (gamma is None or getattr(gamma, "external", False)):
        raise ValueError("a GFNN defence model needs its built-in grid coordinate (the minmax of eq. 5.10) in the "
                         "model file; this one expects gamma from outside (train one with `gfnn sword train`)")


class SwordAnimator:
    """Streaming defence animation of one character.

    ``model``: a :class:`gfnn.runtime.RuntimeModel` (or anything with ``predict(x)``);
    ``skeleton_names``: joint names (the take's skeleton); ``init_positions``: the last
    ``2 S + 1`` poses ``(2 S + 1, J, 3)`` to start from (e.g. a guard pose repeated).
    ``step(player_hilt, player_tip)`` returns the next pose ``(positions (J, 3), rotations
    (J, 4))``; ``rejected`` / ``held_inputs`` count rejected predictions and held samples.
    """

    def __init__(self, model, skeleton_names, init_positions, spec: SwordSpec = SwordSpec(), blend: float = 0.5,
                 max_abs_cm: float = 1000.0, rest_hilt=REST_HILT, rest_tip=REST_TIP):
        if hasattr(model, "header"):   # a model file's runtime: say now what cannot drive this character
            check_sword_runtime(model, spec, list(skeleton_names))
        self._loop = _Loop(model, skeleton_names, np.asarray(init_positions)[None], spec, blend, max_abs_cm,
                           rest_hilt, rest_tip)

    def step(self, player_hilt, player_tip) -> tuple[np.ndarray, np.ndarray]:
        """Take the player's sword at ``t`` and return the character's pose at ``t + 1``."""
        p, r = self._loop.step(player_hilt, player_tip)   # _as_points makes them (1, 3) or missing
        return p[0], r[0]

    def observe(self, player_hilt, player_tip, pose=None) -> None:
        """Record a frame without predicting: the player's sword sample and, optionally, the
        character's pose ``(positions (J, 3), rotations (J, 4))`` shown instead of the model's
        (an attack clip being played, a blend back to the defence: §5.6.1). Without ``pose``
        only the player's history moves (priming before the first shown pose); a non-finite
        pose counts as the last one shown again."""
        lp = self._loop
        lp._player_sample(player_hilt, player_tip)
        if pose is not None:
            p, r = (np.asarray(a, dtype=np.float64) for a in pose)
            if p.shape != lp.pos.shape[2:] or r.shape != (lp.spec.joints, 4):
                raise ValueError(f"pose must be positions {lp.pos.shape[2:]} and rotations ({lp.spec.joints}, 4)")
            if not (np.isfinite(p).all() and np.isfinite(r).all()):
                p, r = lp.pos[0, -1], lp.last_rot[0]   # a bad pose: the last one again, so both windows move
            lp.pos = np.concatenate([lp.pos[:, 1:], p[None, None]], 1)
            lp.last_rot = r[None].copy()

    @property
    def rejected(self) -> int:
        return int(self._loop.rejected[0])

    @property
    def held_inputs(self) -> int:
        return int(self._loop.held_inputs[0])


class RolloutResult:
    """Predicted ``positions`` / ``rotations`` ``(B, T, J, ...)`` (frames ``0 .. 2S`` are the
    given initial poses), per-row ``rejected`` and ``held_inputs`` counts."""

    def __init__(self, positions, rotations, rejected, held_inputs):
        self.positions, self.rotations = positions, rotations
        self.rejected, self.held_inputs = rejected, held_inputs


def rollout(model, takes: list[SwordTake], spec: SwordSpec = SwordSpec(), blend: float = 0.5,
            max_abs_cm: float = 1000.0) -> RolloutResult:
    """Run the loop over equally long ``takes`` from their own first ``2 S + 1`` poses, fed
    with their recorded player swords; frame ``t + 1`` is predicted from inputs at ``t``."""
    if not takes:
        raise ValueError("rollout: no takes")
    for t in takes:
        check_take_rate(t)
    T = takes[0].num_frames
    if any(t.num_frames != T for t in takes):
        raise ValueError(f"rollout: takes must have equal lengths, got {sorted({t.num_frames for t in takes})}")
    h = spec.history + 1
    if T <= h:
        raise ValueError(f"rollout: takes of {T} frames are too short (need more than {h})")
    names = takes[0].skeleton.names
    loop = _Loop(model, names, np.stack([t.positions[:h] for t in takes]), spec, blend, max_abs_cm,
                 REST_HILT, REST_TIP)
    B, J = len(takes), spec.joints
    pos = np.empty((B, T, J, 3))
    rot = np.empty((B, T, J, 4))
    pos[:, :h] = loop.pos
    rot[:, :h] = np.stack([t.rotations[:h] for t in takes])
    loop.last_rot = rot[:, h - 1].copy()
    ph = np.stack([t.player_hilt for t in takes])
    pt = np.stack([t.player_tip for t in takes])
    # prime the player history with frames 0 .. 2S - 1, then predict t + 1 from t = 2S ...
    loop._player_sample(ph[:, 0], pt[:, 0])
    loop.player[:] = loop.last_good[:, None]
    for t in range(1, h - 1):
        loop._player_sample(ph[:, t], pt[:, t])
    for t in range(h - 1, T - 1):
        p, r = loop.step(ph[:, t], pt[:, t])
        pos[:, t + 1], rot[:, t + 1] = p, r
    return RolloutResult(pos, rot, loop.rejected.copy(), loop.held_inputs.copy())
