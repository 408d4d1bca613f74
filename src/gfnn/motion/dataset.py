"""Any folder of BVH files as a dataset; conversion to the internal convention (thesis §4.2).

A small TOML file (:class:`DatasetConfig`) says where the files are, their units, which
world axis is up, which way the character faces, and which joints play which role (root,
feet, head, hands, and the joints used to measure the facing direction)::

    name = "bandai"
    path = "../shared/data/bvh/bandai"   # relative to this TOML file
    glob = "*.bvh"
    units = "cm"          # m, cm, mm, in, ft, or a number of cm per file unit
    up = "+y"             # the file's up axis
    forward = "+z"        # the file's forward axis (where the character faces at yaw 0)
    fps = 24.0            # resample to this rate; 0 keeps the file's rate
    [roles]
    root = "Hips"
    head = "Head"
    feet = ["Toes_L", "Toes_R"]
    hands = ["Hand_L", "Hand_R"]
    spine = [["Hips", "Chest"]]                            # back -> front pairs
    lateral = [["UpperLeg_L", "UpperLeg_R"], ["UpperArm_L", "UpperArm_R"]]  # left, right
    [split]
    test_fraction = 0.2
    seed = 0

Internal convention: centimetres, y up, character forward +z, right-handed (+x = the
character's left). :func:`to_internal` rotates (and, for a left-handed source, reflects)
the world and scales lengths; it never changes joint names or the hierarchy.

Facing direction (:func:`facing_directions`): the horizontal projection of the sum of
(a) each unit ``spine`` vector back->front and (b) for each unit ``lateral`` vector
left - right, ``lateral x up`` (which points forward in a right-handed y-up frame),
smoothed over ``window_s`` and normalised. Vertical spines (humans) contribute almost
nothing, so the same rule serves dogs and people.
"""

from __future__ import annotations

import hashlib
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gfnn.fsutil import read_text
from gfnn.motion import quat as Q
from gfnn.motion.skeleton import Motion, check_fps

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["UNITS_CM", "JointRoles", "DatasetConfig", "to_internal", "world_matrix",
           "facing_directions", "root_trajectory", "split_by_take", "load_dataset"]

UNITS_CM = {"m": 100.0, "cm": 1.0, "mm": 0.1, "in": 2.54, "ft": 30.48, "dm": 10.0}


def _axis_vec(spec: str) -> np.ndarray:
    s = spec.strip().lower()
    sign = -1.0 if s.startswith("-") else 1.0
    s = s.lstrip("+-")
    if s not in ("x", "y", "z"):
        raise ValueError(f"axis must be one of +x, -x, +y, -y, +z, -z; got {spec!r}")
    v = np.zeros(3)
    v["xyz".index(s)] = sign
    return v


def units_to_cm(units: str | float) -> float:
    if isinstance(units, (int, float)) and not isinstance(units, bool):
        if not (math.isfinite(units) and units > 0):
            raise ValueError(f"units: scale must be a positive number of cm per unit, got {units}")
        return float(units)
    try:
        return UNITS_CM[units.strip().lower()]
    except KeyError:
        raise ValueError(f"units: unknown unit {units!r}; use one of {sorted(UNITS_CM)} "
                         "or a number of cm per unit") from None


def world_matrix(up: str = "+y", forward: str = "+z", right_handed: bool = True
                 ) -> np.ndarray:
    """3x3 matrix mapping the source's axes to ours: ``up -> +y``, ``forward -> +z``.

    For a right-handed source this is a rotation; for a left-handed one (``right_handed
    = False``, e.g. Unity exports) it also flips the lateral axis (det = -1).
    """
    u, f = _axis_vec(up), _axis_vec(forward)
    if abs(u @ f) > 0.5:
        raise ValueError(f"up {up!r} and forward {forward!r} must be different axes")
    lat = np.cross(u, f)  # source's "left" for a right-handed source
    if not right_handed:
        lat = -lat
    src = np.stack([lat, u, f], axis=1)  # columns: source vectors of our x, y, z
    return src.T  # orthogonal: inverse = transpose


def to_internal(motion: Motion, units: str | float = "cm", up: str = "+y",
                forward: str = "+z", right_handed: bool = True) -> Motion:
    """The same clip in centimetres, y up, facing +z (see the module docstring)."""
    s = units_to_cm(units)
    m = world_matrix(up, forward, right_handed)
    out = motion.copy()
    if np.linalg.det(m) < 0:
        # reflect the source world through its x = 0 plane (joint names unchanged), then
        # the rest is a proper rotation: m = (m D) D with D = diag(-1, 1, 1)
        out = out.mirror("x", mirror_map=np.arange(len(out.skeleton)))
        m = m @ np.diag([-1.0, 1.0, 1.0])
    sk = out.skeleton
    sk.offsets = sk.offsets * s
    sk.end_sites = {k: v * s for k, v in sk.end_sites.items()}
    pos = out.positions * s
    rot = out.rotations.copy()
    if not np.allclose(m, np.eye(3)):
        qm = Q.q_from_matrix(m)
        pos[:, 0] = pos[:, 0] @ m.T
        rot[:, 0] = Q.qmul(qm, rot[:, 0])
    return Motion(sk, out.fps, rot, pos, out.name)


def facing_directions(global_positions: np.ndarray, spine: Sequence[tuple[int, int]] = (),
                      lateral: Sequence[tuple[int, int]] = (), fps: float = 24.0,
                      window_s: float = 0.25) -> np.ndarray:
    """Unit horizontal facing vectors ``(T, 3)`` (y up) from joint positions (module doc)."""
    from gfnn.motion.render import box_smooth

    g = np.asarray(global_positions, dtype=np.float64)
    up = np.array([0.0, 1.0, 0.0])
    acc = np.zeros(g.shape[:1] + (3,))
    for a, b in spine:
        v = g[:, b] - g[:, a]
        acc += v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)
    for left, right in lateral:
        v = g[:, left] - g[:, right]
        v = v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)
        acc += np.cross(v, up)
    if not spine and not lateral:
        raise ValueError("facing_directions: give spine and/or lateral joint pairs")
    acc[:, 1] = 0.0
    acc = box_smooth(acc, max(1, int(round(window_s * fps))))
    n = np.linalg.norm(acc, axis=-1, keepdims=True)
    out = np.where(n > 1e-9, acc / np.maximum(n, 1e-12), [0.0, 0.0, 1.0])
    return out


def root_trajectory(motion: Motion, roles: JointRoles, window_s: float = 0.25
                    ) -> dict[str, np.ndarray]:
    """Root path on the ground and facing: ``position (T,3)`` (y = 0), ``direction (T,3)``,
    ``yaw (T,)`` (radians about +y, 0 = facing +z, unwrapped), ``velocity (T,3)``."""
    g = motion.global_positions()
    sk = motion.skeleton
    spine = [(sk.index(a), sk.index(b)) for a, b in roles.spine]
    lateral = [(sk.index(a), sk.index(b)) for a, b in roles.lateral]
    d = facing_directions(g, spine, lateral, motion.fps, window_s)
    p = g[:, sk.index(roles.root)].copy()
    p[:, 1] = 0.0
    yaw = np.unwrap(np.arctan2(d[:, 0], d[:, 2]))
    vel = np.gradient(p, axis=0) * motion.fps if len(p) > 1 else np.zeros_like(p)
    return {"position": p, "direction": d, "yaw": yaw, "velocity": vel}


def split_by_take(names: Sequence[str], test_fraction: float = 0.2, seed: int = 0
                  ) -> tuple[list[str], list[str]]:
    """Deterministic train/test split of whole takes (never of frames).

    Takes are ordered by a seeded hash of their name and the first
    ``round(test_fraction * n)`` (at least one when ``n >= 2`` and the fraction > 0) go to
    the test set, so adding a take never moves other takes across the split's order.
    """
    if not 0.0 <= test_fraction < 1.0:
        raise ValueError(f"test_fraction must be in [0, 1), got {test_fraction}")
    names = sorted(set(names))
    key = {n: hashlib.sha256(f"{seed}:{n}".encode()).hexdigest() for n in names}
    order = sorted(names, key=lambda n: key[n])
    k = int(round(test_fraction * len(names)))
    if test_fraction > 0 and len(names) >= 2:
        k = max(k, 1)
    test = sorted(order[:k])
    train = sorted(order[k:])
    return train, test


@dataclass
class JointRoles:
    """Which joints play which part (names as in the files)."""

    root: str = "Hips"
    head: str | None = None
    feet: list[str] = field(default_factory=list)
    hands: list[str] = field(default_factory=list)
    spine: list[tuple[str, str]] = field(default_factory=list)
    lateral: list[tuple[str, str]] = field(default_factory=list)

    def check(self, names: Sequence[str], source: str = "") -> None:
        known = set(names)
        used = [self.root, *( [self.head] if self.head else []), *self.feet, *self.hands,
                *(n for p in self.spine for n in p), *(n for p in self.lateral for n in p)]
        missing = sorted({n for n in used if n not in known})
        if missing:
            raise ValueError(f"{source}: roles name joints not in the skeleton: {missing}")


@dataclass
class DatasetConfig:
    """A folder of BVH files and how to read them (see the module docstring)."""

    path: Path
    name: str = "dataset"
    glob: str = "*.bvh"
    units: str | float = "cm"
    up: str = "+y"
    forward: str = "+z"
    right_handed: bool = True
    fps: float = 24.0
    roles: JointRoles = field(default_factory=JointRoles)
    test_fraction: float = 0.2
    seed: int = 0

    @classmethod
    def from_toml(cls, file: str | Path) -> DatasetConfig:
        file = Path(file)
        try:
            raw = tomllib.loads(read_text(file))
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{file}: {exc}") from None
        return cls.from_dict(raw, base=file.parent, source=str(file))

    @classmethod
    def from_dict(cls, raw: dict, base: Path | None = None, source: str = "<config>"
                  ) -> DatasetConfig:
        def typed(d: dict, key: str, kinds: tuple, what: str, prefix: str = ""):
            """``d[key]`` (None if absent) checked against ``kinds`` (a bool is no number)."""
            v = d.get(key)
            if v is not None and (not isinstance(v, kinds) or isinstance(v, bool) != (bool in kinds)):
                raise ValueError(f"{source}: field '{prefix}{key}' must be {what}, got {v!r}")
            return v

        def names(d: dict, key: str, pairs: bool = False) -> list:
            v = typed(d, key, (list,), "a list of [a, b] joint name pairs" if pairs else
                      "a list of joint names", "roles.") or []
            for x in v:
                if pairs and not (isinstance(x, list) and len(x) == 2 and all(isinstance(n, str) for n in x)):
                    raise ValueError(f"{source}: roles.{key} entries must be [a, b] pairs, got {x!r}")
                if not pairs and not isinstance(x, str):
                    raise ValueError(f"{source}: roles.{key} entries must be joint names, got {x!r}")
            return v

        raw = dict(raw)
        known = {"name", "path", "glob", "units", "up", "forward", "right_handed", "fps",
                 "roles", "split"}
        extra = sorted(set(raw) - known)
        if extra:
            raise ValueError(f"{source}: unknown field(s) {extra}; known: {sorted(known)}")
        if "path" not in raw:
            raise ValueError(f"{source}: field 'path' is required")
        typed(raw, "path", (str, Path), "a path string")
        for k in ("name", "glob", "up", "forward"):
            typed(raw, k, (str,), "a string")
        typed(raw, "units", (str, int, float), "a unit name or a number of cm per unit")
        typed(raw, "right_handed", (bool,), "true or false")
        fps = typed(raw, "fps", (int, float), "a number")
        if fps is not None and not (math.isfinite(fps) and fps >= 0):
            raise ValueError(f"{source}: fps must be >= 0 (0 keeps the file rate), got {fps!r}")
        path = Path(raw["path"])
        if base is not None and not path.is_absolute():
            path = base / path
        roles_raw = dict(typed(raw, "roles", (dict,), "a table ([roles])") or {})
        rk = {"root", "head", "feet", "hands", "spine", "lateral"}
        bad = sorted(set(roles_raw) - rk)
        if bad:
            raise ValueError(f"{source}: unknown field(s) roles.{bad}; known: {sorted(rk)}")
        typed(roles_raw, "root", (str,), "a joint name", "roles.")
        typed(roles_raw, "head", (str,), "a joint name", "roles.")
        for k in ("feet", "hands"):
            names(roles_raw, k)
        for k in ("spine", "lateral"):
            names(roles_raw, k, pairs=True)
        roles = JointRoles(
            root=str(roles_raw.get("root", "Hips")),
            head=roles_raw.get("head"),
            feet=[str(x) for x in roles_raw.get("feet", [])],
            hands=[str(x) for x in roles_raw.get("hands", [])],
            spine=[(str(a), str(b)) for a, b in roles_raw.get("spine", [])],
            lateral=[(str(a), str(b)) for a, b in roles_raw.get("lateral", [])],
        )
        split = dict(typed(raw, "split", (dict,), "a table ([split])") or {})
        bad = sorted(set(split) - {"test_fraction", "seed"})
        if bad:
            raise ValueError(f"{source}: unknown field(s) split.{bad}")
        tf = typed(split, "test_fraction", (int, float), "a number", "split.")
        if tf is not None and not 0.0 <= tf < 1.0:
            raise ValueError(f"{source}: field 'split.test_fraction' must be in [0, 1), got {tf!r}")
        typed(split, "seed", (int,), "an integer", "split.")
        cfg = cls(path=path, name=str(raw.get("name", "dataset")),
                  glob=str(raw.get("glob", "*.bvh")), units=raw.get("units", "cm"),
                  up=str(raw.get("up", "+y")), forward=str(raw.get("forward", "+z")),
                  right_handed=bool(raw.get("right_handed", True)),
                  fps=float(raw.get("fps", 24.0)), roles=roles,
                  test_fraction=float(split.get("test_fraction", 0.2)),
                  seed=int(split.get("seed", 0)))
        try:
            units_to_cm(cfg.units)
            world_matrix(cfg.up, cfg.forward)
        except ValueError as exc:
            raise ValueError(f"{source}: {exc}") from None
        if cfg.fps:                                   # 0 keeps the file's rate
            check_fps(cfg.fps, str(source), "field 'fps'")
        g = Path(cfg.glob)
        if not cfg.glob.strip() or g.is_absolute() or ".." in g.parts:
            raise ValueError(f"{source}: field 'glob' must be a file pattern inside 'path' (e.g. \"*.bvh\" or "
                             f"\"takes/*.bvh\"), got {cfg.glob!r}")
        return cfg

    def files(self) -> list[Path]:
        return sorted(self.path.glob(self.glob))


def load_dataset(config: DatasetConfig | str | Path) -> dict[str, Motion]:
    """Load every clip of ``config`` in the internal convention, keyed by file stem."""
    from gfnn.motion.bvh import load_bvh

    if not isinstance(config, DatasetConfig):
        config = DatasetConfig.from_toml(config)
    files = config.files()
    if not files:
        raise FileNotFoundError(f"dataset {config.name!r}: no files match "
                                f"{config.path / config.glob}")
    out: dict[str, Motion] = {}
    for f in files:
        m = load_bvh(f)
        config.roles.check(m.skeleton.names, str(f))
        m = to_internal(m, config.units, config.up, config.forward, config.right_handed)
        if config.fps and abs(m.fps - config.fps) > 1e-9:
            m = m.resample(config.fps)
        out[f.stem] = m
    return out
