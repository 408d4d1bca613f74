"""Loaders for the real dog motion capture of Zhang, Starke, Komura and Saito (2018).

The thesis's chapter 4 trains on this data resampled to 24 fps with J = 27 joints
(§4.2, lines 2022-2126). The clips live outside the repository (CC BY-NC 4.0), by default in
``<repo>/../shared/data/dog`` or ``$GFNN_DATA/dog``; see ``../shared/data/README.md``.

Two sources, both metres, 60 fps, y up, right-handed (checked: the left joints lie on the
``up x forward`` side):

* ``joint_pos/dog_*_joint_pos.txt``: 81 comma-separated world coordinates per line
  (27 joints x 3), positions only;
* ``npz/D1_*.npz``: world ``positions`` and GLOBAL ``quaternions`` (x, y, z, w).

Everything is converted to the internal convention (cm, y up, forward +z) and, by
default, resampled to 24 fps.

Rotations from positions (:func:`motion_from_positions`), joint by joint, parents first,
for a skeleton whose rest pose (all local rotations identity) is a real standing frame
(:func:`standing_frame` of ``dog_walk01``) turned to face +z (:func:`dog_skeleton`):

* a joint with several children whose rest offsets are non-zero (Hips: both hips and the
  tail; Spine1: neck and both shoulders) gets the global rotation that best maps the rest
  child offsets onto the observed child vectors (Kabsch / Wahba, batched SVD);
* a joint with one such child gets the *twist-free* swing: its parent's global rotation
  followed by the shortest arc (:func:`gfnn.motion.quat.q_between`) taking the rotated rest
  bone onto the observed bone, so its local rotation has no twist about the bone;
* a joint without such children (the ``*Site`` end joints) copies its parent's rotation.

Joint translations are then the rigid rest offsets (the capture comes from a fitted rigid
skeleton, bone lengths vary by < 3e-5 m), so FK reproduces the observed positions to well
under a millimetre (tested). The facing direction and root trajectory come from
:func:`gfnn.motion.dataset.root_trajectory` with :data:`DOG_ROLES`: the Hips->Spine1
vector plus ``lateral x up`` of the hip (UpLeg) and shoulder (Arm) lines, projected on the
ground.

Three npz takes are the same recordings as text clips (:data:`NPZ_DUPLICATES`); the take
list drops the npz copies, and :func:`dog_split` splits whole takes, never frames.
"""

from __future__ import annotations

import io
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gfnn.fsutil import atomic_write_text
from gfnn.fsutil import read_npz as read_npz_arrays
from gfnn.motion import quat as Q
from gfnn.motion.dataset import JointRoles, facing_directions, split_by_take
from gfnn.motion.skeleton import Motion, Skeleton, check_fps

__all__ = [
    "DOG_JOINTS", "DOG_PARENTS", "DOG_FEET", "DOG_FOOT_LABELS", "DOG_ROLES", "NPZ_DUPLICATES",
    "SOURCE_FPS", "standing_frame", "symmetric_offsets", "data_root", "dog_dir", "read_joint_pos", "read_npz", "dog_skeleton",
    "motion_from_positions", "load_joint_pos", "load_npz", "DogTake", "list_takes",
    "dog_split", "load_dog", "convert_dog",
]

DOG_JOINTS: tuple[str, ...] = (
    "Hips", "Spine", "Spine1", "Neck", "Head", "HeadSite",
    "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand", "LeftHandSite",
    "RightShoulder", "RightArm", "RightForeArm", "RightHand", "RightHandSite",
    "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftFootSite",
    "RightUpLeg", "RightLeg", "RightFoot", "RightFootSite",
    "Tail", "Tail1", "Tail1Site",
)
DOG_PARENTS: tuple[int, ...] = (-1, 0, 1, 2, 3, 4, 2, 6, 7, 8, 9, 2, 11, 12, 13, 14,
                                0, 16, 17, 18, 0, 20, 21, 22, 0, 24, 25)
#: feet used for contacts: fore = *HandSite, hind = *FootSite (as in the gait statistics)
DOG_FEET: tuple[str, ...] = ("LeftHandSite", "RightHandSite", "LeftFootSite", "RightFootSite")
DOG_FOOT_LABELS: tuple[str, ...] = ("LF", "RF", "LH", "RH")
DOG_ROLES = JointRoles(root="Hips", head="Head", feet=list(DOG_FEET),
                       hands=[], spine=[("Hips", "Spine1")],
                       lateral=[("LeftUpLeg", "RightUpLeg"), ("LeftArm", "RightArm")])
#: npz take -> text clip of the same recording
NPZ_DUPLICATES: dict[str, str] = {"D1_008_KAN01_001": "dog_walk01",
                                  "D1_031_KAN01_001": "dog_run04",
                                  "D1_047_KAN01_001": "dog_turn00"}
SOURCE_FPS = 60.0
MAX_ABS_POSITION_M = 1e4  # a dog clip in metres never leaves 10 km of its origin
_M_TO_CM = 100.0
_REFERENCE_TAKE = "dog_walk01"  # its stillest standing frame is the shared rest pose


def data_root() -> Path:
    """``$GFNN_DATA`` or ``<repo>/../shared/data``."""
    env = os.environ.get("GFNN_DATA")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[3].parent / "shared" / "data"


def dog_dir(root: str | Path | None = None) -> Path:
    """The dog folder (``<root>/dog`` or ``<data_root()>/dog``); FileNotFoundError if absent."""
    d = (Path(root) if root is not None else data_root() / "dog")
    if d.name != "dog" and (d / "dog").is_dir():
        d = d / "dog"
    if not d.is_dir():
        raise FileNotFoundError(f"dog data not found at {d} (set GFNN_DATA to the folder "
                                "holding dog/)")
    return d


def read_joint_pos(path: str | Path) -> np.ndarray:
    """``(T, 27, 3)`` world positions in metres from a ``*_joint_pos.txt`` clip."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a text clip (byte {exc.start} is not UTF-8)") from None
    n = 3 * len(DOG_JOINTS)
    try:   # the fast path: one vectorised parse; any problem re-reads line by line to name it
        a = np.loadtxt(io.StringIO(text.replace(",", " ")), dtype=np.float64, ndmin=2, comments=None)
    except ValueError:
        a = None
    if a is not None and a.shape[0] > 0 and a.shape[1] == n and np.isfinite(a).all():
        return _spread(a.reshape(len(a), len(DOG_JOINTS), 3), path)
    rows = []
    for i, line in enumerate(text.splitlines(), 1):
        toks = [t for t in line.replace(",", " ").split()]
        if not toks:
            continue
        if len(toks) != 3 * len(DOG_JOINTS):
            raise ValueError(f"{path}, line {i}: {len(toks)} values, expected "
                             f"{3 * len(DOG_JOINTS)} (27 joints x 3)")
        try:
            row = [float(t) for t in toks]
        except ValueError:
            bad = next(t for t in toks if not _is_float(t))
            raise ValueError(f"{path}, line {i}: {bad!r} is not a number") from None
        bad = [t for t, v in zip(toks, row) if not np.isfinite(v)]
        if bad:
            raise ValueError(f"{path}, line {i}: {bad[0]!r} is not finite")
        rows.append(row)
    if not rows:
        raise ValueError(f"{path}: no frames")
    return _spread(np.asarray(rows, dtype=np.float64).reshape(len(rows), len(DOG_JOINTS), 3), path)


def _spread(p: np.ndarray, path) -> np.ndarray:
    """``p``, unless its joints sit at one point in every frame (an all-zero export: no skeleton)."""
    if np.ptp(p, axis=1).max() < 1e-6:
        raise ValueError(f"{path}: every joint is at one point in every frame ({len(p)} frames): not a motion "
                         "capture export")
    return p


def _is_float(t: str) -> bool:
    try:
        float(t)
    except ValueError:
        return False
    return True


def read_npz(path: str | Path) -> dict:
    """The fields of an npz clip (``allow_pickle=False``), checked against the dog layout."""
    path = Path(path)
    need = {"positions", "quaternions", "bone_names", "parent_indices", "framerate"}
    d = read_npz_arrays(path, ValueError, ".npz clip")      # FileNotFoundError passes through
    missing = sorted(need - set(d))
    if missing:
        raise ValueError(f"{path}: missing fields {missing}")
    names = [str(n) for n in d["bone_names"]] if d["bone_names"].ndim == 1 else []
    par = d["parent_indices"]
    if (tuple(names) != DOG_JOINTS or par.ndim != 1 or not np.issubdtype(par.dtype, np.integer)
            or tuple(int(p) for p in par) != DOG_PARENTS):
        raise ValueError(f"{path}: fields 'bone_names' / 'parent_indices' differ from the 27-joint dog")
    for k, width in (("positions", 3), ("quaternions", 4)):
        a = d[k]
        if a.ndim != 3 or a.shape[1:] != (27, width) or len(a) < 1 or a.dtype.kind not in "fiu":
            raise ValueError(f"{path}: field {k!r} has shape {a.shape} and dtype {a.dtype}, "
                             f"expected numbers of shape (T >= 1, 27, {width})")
        if not np.isfinite(a).all():
            t, j = np.argwhere(~np.isfinite(a).all(-1))[0]
            raise ValueError(f"{path}: field {k!r} is not finite at frame {t}, joint {DOG_JOINTS[j]!r}")
    if len(d["positions"]) != len(d["quaternions"]):
        raise ValueError(f"{path}: fields 'positions' and 'quaternions' have {len(d['positions'])} "
                         f"and {len(d['quaternions'])} frames")
    norms = np.linalg.norm(d["quaternions"], axis=-1)
    if (norms < 1e-6).any():
        t, j = np.argwhere(norms < 1e-6)[0]
        raise ValueError(f"{path}: field 'quaternions' is zero at frame {t}, joint {DOG_JOINTS[j]!r}")
    fr = d["framerate"]
    if fr.shape not in ((), (1,)) or fr.dtype.kind not in "fiu" or not (np.isfinite(fr).all() and fr.item() > 0):
        raise ValueError(f"{path}: field 'framerate' must be one positive number, got {fr!r}")
    fps = check_fps(fr.item(), str(path), "field 'framerate'")
    if np.abs(d["positions"]).max() > MAX_ABS_POSITION_M:
        raise ValueError(f"{path}: field 'positions' reaches {np.abs(d['positions']).max():.3g} m; a clip in "
                         f"metres stays within {MAX_ABS_POSITION_M:g} m (mis-scaled or corrupt)")
    return {
        "positions": d["positions"].astype(np.float64),
        "quaternions": Q.qnormalize(d["quaternions"].astype(np.float64)),
        "names": names,
        "parents": np.asarray(d["parent_indices"], dtype=np.int64),
        "fps": fps,
        "name": str(d.get("name", path.stem)),
    }


def dog_skeleton(reference: np.ndarray, names=DOG_JOINTS, parents=DOG_PARENTS,
                 symmetric: bool = True) -> Skeleton:
    """Skeleton whose rest pose is the frame ``reference`` ``(J, 3)``, turned to face +z.

    The root offset is zero (the root's height and path are in the per-frame root
    translation); every other offset is the reference bone vector, yaw-aligned. With
    ``symmetric`` the rest pose is made left/right symmetric about the x = 0 plane (see
    :func:`symmetric_offsets`), so that :meth:`Motion.mirror` maps a clip onto the *same*
    skeleton and mirrored clips can be mixed with the originals.
    """
    ref = np.asarray(reference, dtype=np.float64)
    par = np.asarray(parents)
    idx = {n: i for i, n in enumerate(names)}
    d = facing_directions(ref[None], [(idx[a], idx[b]) for a, b in DOG_ROLES.spine],
                          [(idx[a], idx[b]) for a, b in DOG_ROLES.lateral], window_s=0)[0]
    yaw = np.arctan2(d[0], d[2])
    q = Q.q_from_axis_angle([0.0, 1.0, 0.0], -yaw)
    off = np.zeros_like(ref)
    off[1:] = Q.qrot(q, ref[1:] - ref[par[1:]])
    sk = Skeleton(list(names), par, off)
    if symmetric:
        sk.offsets = symmetric_offsets(sk)
    return sk


def symmetric_offsets(skeleton: Skeleton) -> np.ndarray:
    """Rest offsets made mirror-symmetric about x = 0, keeping bone lengths.

    1. Each joint with several children containing a left/right pair (the pelvis: both hips
       and the tail; the chest: both shoulders and the neck) has its children's offsets
       rotated together, by the shortest arc taking the pair's left - right vector onto
       +x (the character's left). A rigid, symmetric cluster (as the capture rig's) is then
       symmetric about x = 0, so fitting it later (Kabsch) stays exact.
    2. Every left/right pair gets the mean of its offset and its partner's reflected
       offset (rescaled to their mean length); every central bone loses its x component
       (rescaled to its length).
    """
    off = skeleton.offsets.copy()
    mm = skeleton.mirror_map()
    J = len(skeleton)
    live = np.linalg.norm(off, axis=-1) > 1e-9
    for j in range(J):
        kids = [c for c in skeleton.children(j) if live[c]]
        pair = [c for c in kids if mm[c] != c and mm[c] in kids and "left" in
                skeleton.names[c].lower()]
        if len(kids) >= 2 and pair:
            lft = pair[0]
            q = Q.q_between(off[lft] - off[mm[lft]], [1.0, 0.0, 0.0])
            off[kids] = Q.qrot(q, off[kids])
    s = np.array([-1.0, 1.0, 1.0])
    lengths = np.linalg.norm(off, axis=-1)
    sym = 0.5 * (off + off[mm] * s)
    n = np.linalg.norm(sym, axis=-1)
    target = 0.5 * (lengths + lengths[mm])
    out = np.where((n > 1e-9)[:, None], sym * (target / np.maximum(n, 1e-12))[:, None], off)
    out[0] = skeleton.offsets[0]
    return out


def _kabsch(rest: np.ndarray, obs: np.ndarray) -> np.ndarray:
    """Rotations ``(T, 4)`` best mapping rest vectors ``(C, 3)`` onto observed ``(T, C, 3)``."""
    h = np.einsum("ci,tcj->tij", rest, obs)  # sum_c rest_c obs_c^T
    u, _, vt = np.linalg.svd(h)
    v = np.swapaxes(vt, -1, -2)
    ut = np.swapaxes(u, -1, -2)
    det = np.linalg.det(v @ ut)
    dmat = np.broadcast_to(np.eye(3), h.shape).copy()
    dmat[:, 2, 2] = np.sign(np.where(det == 0, 1.0, det))
    return Q.q_from_matrix(v @ dmat @ ut)


def motion_from_positions(skeleton: Skeleton, fps: float, positions: np.ndarray,
                          name: str = "", rigid: bool = True) -> Motion:
    """Local rotations from world joint positions ``(T, J, 3)`` (method: module docstring).

    ``rigid``: non-root translations are the skeleton offsets (True) or the observed bone
    vectors in the parent frame (False: FK then reproduces ``positions`` exactly).
    """
    p = np.asarray(positions, dtype=np.float64)
    T, J = p.shape[:2]
    if J != len(skeleton):
        raise ValueError(f"motion_from_positions: {J} joints, skeleton has {len(skeleton)}")
    par = skeleton.parents
    off = skeleton.offsets
    live = np.linalg.norm(off, axis=-1) > 1e-9
    kids = [[c for c in skeleton.children(j) if live[c]] for j in range(J)]
    G = np.empty((T, J, 4))
    for j in range(J):
        gp = Q.identity((T,)) if j == 0 else G[:, par[j]]
        ks = kids[j]
        if len(ks) >= 2:
            G[:, j] = _kabsch(off[ks], p[:, ks] - p[:, j:j + 1])
        elif len(ks) == 1:
            c = ks[0]
            swing = Q.q_between(Q.qrot(gp, off[c]), p[:, c] - p[:, j])
            G[:, j] = Q.qnormalize(Q.qmul(swing, gp))
        else:
            G[:, j] = gp
    m = Motion.from_global(skeleton, fps, p, G, name)
    if rigid:
        m.positions[:, 1:] = off[1:]
    return m


def standing_frame(positions: np.ndarray) -> int:
    """Index of the stillest frame among those where the Hips stand high (upright dog).

    Upright: Hips height above 90 % of its 95th percentile; stillness: the summed joint
    speed, smoothed over 9 frames.
    """
    from gfnn.motion.render import box_smooth

    p = np.asarray(positions, dtype=np.float64)
    h = p[:, 0, 1]
    upright = h > 0.9 * np.percentile(h, 95)
    if len(p) < 2:
        return 0
    speed = np.linalg.norm(np.gradient(p, axis=0), axis=-1).sum(-1)
    speed = box_smooth(speed, 9)
    return int(np.argmin(np.where(upright, speed, np.inf)))


def _reference_skeleton(root: Path | None) -> Skeleton:
    d = dog_dir(root)
    ref = d / "joint_pos" / f"{_REFERENCE_TAKE}_joint_pos.txt"
    if ref.exists():
        pos = read_joint_pos(ref)
    else:  # fall back to the first take of any kind
        takes = list_takes(d)
        if not takes:
            raise FileNotFoundError(f"no dog clips in {d}")
        t = takes[0]
        pos = read_joint_pos(t.path) if t.kind == "joint_pos" else read_npz(t.path)["positions"]
    return dog_skeleton(pos[standing_frame(pos)] * _M_TO_CM)


def load_joint_pos(path: str | Path, fps: float | None = 24.0,
                   skeleton: Skeleton | None = None, rigid: bool = True) -> Motion:
    """A text clip as a :class:`Motion` (cm, rotations from positions, resampled to ``fps``).

    ``skeleton`` defaults to the clip's own stillest standing frame (:func:`standing_frame`)
    as rest pose; :func:`load_dog` passes
    one shared skeleton so that all takes agree on what a local rotation means.
    """
    path = Path(path)
    pos = read_joint_pos(path) * _M_TO_CM
    sk = skeleton if skeleton is not None else dog_skeleton(pos[standing_frame(pos)])
    name = path.name.replace("_joint_pos.txt", "")
    m = motion_from_positions(sk, SOURCE_FPS, pos, name, rigid)
    return m.resample(fps) if fps else m


def load_npz(path: str | Path, fps: float | None = 24.0, rotations: str = "native",
             skeleton: Skeleton | None = None) -> Motion:
    """An npz clip as a :class:`Motion` in cm.

    ``rotations="native"`` uses the file's GLOBAL quaternions (x, y, z, w) through
    :meth:`Motion.from_global`, with the take's own (constant) local offsets as the skeleton
    (rest pose = the capture rig's bone frames, bones along local +x). ``"positions"``
    ignores them and derives rotations from positions like the text clips (``skeleton``
    shared, or the first frame).
    """
    path = Path(path)
    d = read_npz(path)
    pos = d["positions"] * _M_TO_CM
    src_fps = d["fps"]
    if rotations == "native":
        G = d["quaternions"]
        par = d["parents"]
        loc = Q.qrot(Q.qinv(G[:, par[1:]]), pos[:, 1:] - pos[:, par[1:]])
        off = np.vstack([np.zeros((1, 3)), loc.mean(axis=0)])
        sk = Skeleton(d["names"], par, off)
        m = Motion.from_global(sk, src_fps, pos, G, d["name"])
        m.positions[:, 1:] = off[1:]
    elif rotations == "positions":
        sk = skeleton if skeleton is not None else dog_skeleton(pos[standing_frame(pos)])
        m = motion_from_positions(sk, src_fps, pos, d["name"])
    else:
        raise ValueError(f"rotations must be 'native' or 'positions', got {rotations!r}")
    return m.resample(fps) if fps else m


@dataclass(frozen=True)
class DogTake:
    name: str
    path: Path
    kind: str  # "joint_pos" or "npz"


def list_takes(root: str | Path | None = None, dedupe: bool = True) -> list[DogTake]:
    """All dog takes, sorted by name; ``dedupe`` drops npz copies of text clips."""
    d = dog_dir(root)
    takes = [DogTake(p.name.replace("_joint_pos.txt", ""), p, "joint_pos")
             for p in sorted((d / "joint_pos").glob("*_joint_pos.txt"))]
    have = {t.name for t in takes}
    for p in sorted((d / "npz").glob("*.npz")):
        if dedupe and NPZ_DUPLICATES.get(p.stem) in have:
            continue
        takes.append(DogTake(p.stem, p, "npz"))
    return sorted(takes, key=lambda t: t.name)


def dog_split(takes: list[DogTake] | None = None, test_fraction: float = 0.2, seed: int = 0,
              root: str | Path | None = None) -> tuple[list[str], list[str]]:
    """Deterministic train/test take names (whole takes; see :func:`split_by_take`)."""
    takes = list_takes(root) if takes is None else takes
    return split_by_take([t.name for t in takes], test_fraction, seed)


def load_dog(root: str | Path | None = None, fps: float | None = 24.0,
             names: list[str] | None = None) -> dict[str, Motion]:
    """Every deduplicated take (or ``names``) on one shared skeleton, cm, at ``fps``.

    Rotations are derived from positions for all takes (also the npz ones) so that one rest
    pose defines every local rotation.
    """
    sk = _reference_skeleton(root)
    out = {}
    for t in list_takes(root):
        if names is not None and t.name not in names:
            continue
        if t.kind == "joint_pos":
            out[t.name] = load_joint_pos(t.path, fps, sk)
        else:
            out[t.name] = load_npz(t.path, fps, "positions", sk)
    return out


def convert_dog(out_dir: str | Path, root: str | Path | None = None, fps: float = 24.0,
                test_fraction: float = 0.2, seed: int = 0) -> list[Path]:
    """Write every deduplicated take as ``<out_dir>/<name>.bvh`` (cm, y up, ``fps``) plus
    ``split.json`` (train/test take names). Returns the BVH paths."""
    from gfnn.motion.bvh import save_bvh

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    clips = load_dog(root, fps)
    paths = [save_bvh(m, out_dir / f"{n}.bvh") for n, m in clips.items()]
    train, test = split_by_take(list(clips), test_fraction, seed)
    info = {"source": str(dog_dir(root)), "fps": fps, "units": "cm", "up": "+y",
            "train": train, "test": test,
            "licence": "CC BY-NC 4.0, Zhang, Starke, Komura and Saito 2018 (MANN)"}
    atomic_write_text(out_dir / "split.json", json.dumps(info, indent=2) + "\n")
    return paths
