"""Interactive locomotion: trained controllers driven side by side (``gfnn locomotion play``).

The runtime loop of thesis §4.4 (:class:`~gfnn.locomotion.controller.Controller`: the user's
request blended into the predicted future trajectory, the root moved by the predicted
displacement and turn) for one or more model files at once, all driven by the same request,
so that a GFNN and a MANN (or two seeds, or a cubic grid and its bakes) can be compared by
eye under the same stick. Two modes:

* ``stick``: the request is a world direction (rad, 0 = +z, + towards +x) and a speed
  (cm/s) that the client sends (a gamepad stick or the keyboard); the characters stand side
  by side along x, ``spacing_cm`` apart, and all receive the same request.
* ``path``: each character follows its own copy of the evaluation path (§4.5.1, protocol
  §6: :func:`~gfnn.locomotion.path.evaluation_path` at the requested-speed profile), the
  copies side by side along x as in ``stick``; the path error and the requested speed are
  reported per frame, as the evaluation measures them.

:meth:`PlaySession.step` advances every character one frame (the model's frame rate) and
returns the frame message of ``docs/locomotion_play.md`` (pure data, JSON-ready): root,
facing, joint positions, the past and predicted future trajectory samples, the grid
coordinate (GFNN), the actual speed (root speed over 1 s, as the evaluation measures it),
and the controller's rejected frames and recoveries. Nothing here imports aiohttp
(:mod:`gfnn.web.play` serves it).
"""

from __future__ import annotations

import math
import warnings
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from gfnn.locomotion.controller import Control, Controller, PathFollower
from gfnn.locomotion.path import ClosedPath, SpeedProfile, evaluation_path, evaluation_speed_profile

__all__ = ["PlaySession", "MODES"]

MODES = ("stick", "path")
_SPEED_WINDOW_S = 1.0        # the evaluation's actual-speed window (protocol §6)
_WARNINGS_PER_FRAME = 4      # the controller's warnings raised this frame, sent as text (bounded)
_WARNING_CHARS = 200


@dataclass
class _Character:
    name: str
    controller: Controller
    offset: np.ndarray                      # (3,) world offset of this character's lane
    path: ClosedPath
    follower: PathFollower | None = None
    roots: deque = field(default_factory=deque)
    warnings: int = 0


def _kind(controller: Controller) -> str:
    header = getattr(controller.model, "header", None) or {}
    model = header.get("model") or {}
    grid = header.get("grid") or {}
    kind = str(model.get("type", "model"))
    if kind == "gfnn":
        sizes = "x".join(str(s) for s in grid.get("sizes", []))
        return f"gfnn {grid.get('mode', '')} {sizes}".strip()
    if kind == "mann":
        return f"mann {model.get('num_experts', '')}".strip()
    return kind


class PlaySession:
    """Several controllers under one request (module docstring).

    ``controllers``: built on model files (:func:`gfnn.locomotion.controller.load_controller`);
    ``names``: one label each. ``spacing_cm``: the distance between neighbouring lanes along x.
    """

    def __init__(self, controllers: list[Controller], names: list[str], spacing_cm: float = 250.0,
                 path: ClosedPath | None = None, profile: SpeedProfile | None = None):
        if not controllers:
            raise ValueError("PlaySession needs at least one controller")
        if len(names) != len(controllers):
            raise ValueError(f"{len(names)} names for {len(controllers)} controllers")
        fps = {float(c.spec.fps) for c in controllers}
        if len(fps) != 1:
            raise ValueError(f"the models run at different frame rates ({sorted(fps)}): play them separately")
        if not (math.isfinite(spacing_cm) and spacing_cm >= 0):
            raise ValueError(f"spacing_cm must be a finite number >= 0, got {spacing_cm!r}")
        self.fps = fps.pop()
        self.path = path or evaluation_path()
        self.profile = profile or evaluation_speed_profile()
        n = len(controllers)
        self.characters = []
        for i, (c, name) in enumerate(zip(controllers, names)):
            off = np.array([(i - (n - 1) / 2.0) * spacing_cm, 0.0, 0.0])
            lane = ClosedPath(self.path.points + off[[0, 2]][None], self.path.spacing)
            self.characters.append(_Character(str(name), c, off, lane))
        self.mode = "stick"
        self.request = Control(0.0, 0.0)
        self.index = 0
        self.reset()

    # -- control -------------------------------------------------------------------
    def set_request(self, direction: float, speed: float) -> None:
        """The stick's request (used in ``stick`` mode). Non-finite or absurd values are left to
        the controllers, which ignore or clamp them and count it (``RolloutReport``)."""
        self.request = Control(float(direction), float(speed))

    def set_mode(self, mode: str) -> None:
        """Switch to ``stick`` or ``path``; every character starts again (:meth:`reset`)."""
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        self.mode = mode
        self.reset()

    def reset(self) -> None:
        """Every character back to its lane's start: standing at the lane's origin facing +z
        (``stick``) or at the start of its copy of the path facing along it (``path``)."""
        self.index = 0
        self.request = Control(0.0, 0.0)
        for ch in self.characters:
            if self.mode == "path":
                p0 = ch.path.point_at(0.0)
                ch.controller.reset(root=(p0[0], 0.0, p0[1]), yaw=float(ch.path.yaw_at(0.0)))
                ch.follower = PathFollower(ch.path, self.profile)
            else:
                ch.controller.reset(root=tuple(ch.offset), yaw=0.0)
                ch.follower = None
            ch.roots = deque([ch.controller.root.copy()], maxlen=int(round(_SPEED_WINDOW_S * self.fps)) + 1)

    # -- messages ------------------------------------------------------------------
    def info(self) -> dict:
        """What a client needs before the first frame: frame rate, skeletons, lanes, the path."""
        pts = self.path.points[:: max(1, int(round(20.0 / self.path.spacing)))]     # one point per ~20 cm
        chars = []
        for ch in self.characters:
            c = ch.controller
            sk = c.skeleton or {"names": list(c.spec.joint_names), "parents": list(c.spec.parents)}
            header = getattr(c.model, "header", None) or {}
            grid = header.get("grid") or {}
            chars.append({"name": ch.name, "kind": _kind(c), "names": list(sk["names"]),
                          "parents": [int(p) for p in sk["parents"]], "offset": ch.offset[[0, 2]].tolist(),
                          "grid": grid.get("sizes") if (header.get("model") or {}).get("type") == "gfnn" else None,
                          "max_speed": float(c.config.max_speed)})
        return {"fps": self.fps, "modes": list(MODES), "mode": self.mode, "characters": chars,
                "path": np.round(pts, 1).tolist(), "path_length_cm": round(float(self.path.length), 1)}

    def step(self) -> dict:
        """Advance every character one frame; returns the frame message."""
        out = []
        for ch in self.characters:
            c = ch.controller
            control = ch.follower if ch.follower is not None else self.request
            with warnings.catch_warnings(record=True) as caught:   # counted, reported in the message
                warnings.simplefilter("always")
                fr = c.step(control)
            ch.warnings += len(caught)
            notes = [str(w.message)[:_WARNING_CHARS] for w in caught[:_WARNINGS_PER_FRAME]]
            ch.roots.append(fr.root.copy())
            r = np.asarray(ch.roots)
            speed = float(np.linalg.norm(r[-1] - r[0]) * self.fps / (len(r) - 1)) if len(r) > 1 else 0.0
            past, future = c.trajectory()
            rep = c.report
            rec = {"root": np.round(fr.root[[0, 2]], 2).tolist(), "yaw": round(float(fr.yaw), 4),
                   "joints": np.round(fr.joint_positions, 1).tolist(),
                   "past": np.round(past[:, [0, 2]], 1).tolist(), "future": np.round(future[:, [0, 2]], 1).tolist(),
                   "requested": [round(float(c.desired_direction), 4), round(float(c.desired_speed), 1)],
                   "speed": round(speed, 1),
                   "gamma": None if fr.gamma is None else np.round(fr.gamma, 4).tolist(),
                   "diverged": bool(fr.diverged), "rejected": int(rep.rejected), "recoveries": int(rep.recoveries),
                   "control_ignored": int(rep.control_ignored), "control_clamped": int(rep.control_clamped),
                   "warnings": notes}
            if ch.follower is not None:
                h = ch.follower.history
                rec.update({"path_error": round(float(h["distance"][-1]), 1),
                            "laps": round(float(ch.follower.laps), 4)})
            out.append(rec)
        self.index += 1
        return {"type": "frame", "i": self.index, "mode": self.mode, "characters": out}
