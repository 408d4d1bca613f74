"""``gfnn view``: play motion files in the browser (the client's viewer page).

    gfnn view FILE [FILE ...] [--host 127.0.0.1] [--port 8766] [--units auto|cm|m]

Files: BVH (any skeleton: the procedural dog, the real dog clips, the fighter, locomotion
rollouts, `gfnn fight --bvh`) and sword takes (``.npz`` of :mod:`gfnn.sword.take`, with the
player's sword drawn as a segment). Every file is loaded and validated before the server
starts (a bad file is an error naming it and its line); the page then plays them side by
side with a timeline, speed and frame stepping.

HTTP, read-only, bound to 127.0.0.1 by default:

* ``GET /`` redirects to ``/static/viewer.html``;
* ``GET /clips``: ``[{"index", "name", "source", "fps", "frames", "joints", "units"}]``;
* ``GET /clips/{index}``: ``{"name", "fps", "names", "parents", "positions": [T][J][3],
  "segments": [{"name", "a": [T][3], "b": [T][3]}], ...}``, positions in cm, y up
  (the file's axes; ``--units m`` or an auto-detected metre file is scaled by 100), rounded
  to 0.1 cm, non-finite samples as ``null``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["ViewClip", "load_clip", "create_viewer_app", "run_viewer", "MAX_FRAMES"]

MAX_FRAMES = 200_000   # per file (about 55 min at 60 fps)
_METRE_EXTENT = 10.0   # auto units: a first frame whose largest extent is under this is in metres


@dataclass
class ViewClip:
    """One playable clip: joint positions (T, J, 3) in cm and optional extra segments."""

    name: str
    source: str
    fps: float
    names: list[str]
    parents: list[int]
    positions: np.ndarray
    units: str
    segments: list[dict] = field(default_factory=list)   # {"name", "a": (T, 3), "b": (T, 3)}

    def meta(self, index: int) -> dict:
        return {"index": index, "name": self.name, "source": self.source, "fps": self.fps,
                "frames": int(self.positions.shape[0]), "joints": len(self.names), "units": self.units}

    def to_json(self) -> dict:
        def arr(a):
            a = np.round(np.asarray(a, dtype=np.float64), 1)
            return np.where(np.isfinite(a), a, None).tolist()

        return {**self.meta(0), "names": self.names, "parents": self.parents, "positions": arr(self.positions),
                "segments": [{"name": s["name"], "a": arr(s["a"]), "b": arr(s["b"])} for s in self.segments]}


def _scale(units: str, positions: np.ndarray, path: Path) -> tuple[float, str]:
    if units == "cm":
        return 1.0, "cm"
    if units == "m":
        return 100.0, "m"
    if units != "auto":
        raise ValueError(f"units must be auto, cm or m, got {units!r}")
    first = positions[0][np.isfinite(positions[0]).all(-1)]
    if first.size == 0:
        raise ValueError(f"{path}: the first frame has no finite joint position")
    extent = float(np.max(first.max(0) - first.min(0)))
    return (100.0, "m") if extent < _METRE_EXTENT else (1.0, "cm")


def _npz_fields(path: Path) -> set[str]:
    """The array names in an ``.npz`` (empty when it is not a readable archive)."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as z:
            return {n.removesuffix(".npy") for n in z.namelist()}
    except (OSError, zipfile.BadZipFile):
        return set()


def load_clip(path, units: str = "auto") -> ViewClip:
    """Load a BVH file, a sword take (``.npz``) or a dog mocap take (``.npz`` with positions,
    quaternions and bone names) for viewing; raises ``ValueError`` naming the file for
    anything it cannot play."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    suffix = path.suffix.lower()
    fields = _npz_fields(path) if suffix == ".npz" else set()
    segments: list[dict] = []
    if suffix == ".bvh":
        from gfnn.motion import load_bvh

        motion = load_bvh(path)
    elif fields >= {"positions", "quaternions", "bone_names"}:
        from gfnn.motion.dog import load_npz as load_dog_npz     # a dog mocap take (cm, its own rate)

        motion = load_dog_npz(path, fps=None)
    elif fields >= {"labels", "progress", "valid"}:
        raise ValueError(f"{path}: a tracked gesture take (head and hands), not a clip: `gfnn gesture plot MODEL "
                         f"{path.name}` draws it; the viewer plays BVH, sword takes and dog takes")
    elif suffix == ".npz":
        from gfnn.sword.take import load_npz, to_motion

        take = load_npz(path)
        motion = to_motion(take)
        ok = np.asarray(take.player_valid, bool)[:, None]
        segments.append({"name": "player sword", "a": np.where(ok, take.player_hilt, np.nan),
                         "b": np.where(ok, take.player_tip, np.nan)})
    else:
        raise ValueError(f"{path}: cannot view {suffix or 'files without a suffix'}: pass .bvh or a sword "
                         f"take .npz (gfnn sword generate)")
    pos = np.asarray(motion.global_positions(), dtype=np.float64)
    if pos.ndim != 3 or pos.shape[0] == 0:
        raise ValueError(f"{path}: no frames")
    if pos.shape[0] > MAX_FRAMES:
        raise ValueError(f"{path}: {pos.shape[0]} frames, more than the viewer's {MAX_FRAMES}: cut the file")
    s, unit = _scale(units, pos, path)
    segs = [{"name": g["name"], "a": np.asarray(g["a"], float) * s, "b": np.asarray(g["b"], float) * s}
            for g in segments]
    sk = motion.skeleton
    return ViewClip(path.stem, str(path), float(motion.fps), list(sk.names), [int(p) for p in sk.parents],
                    pos * s, unit, segs)


def create_viewer_app(clips: list[ViewClip]):
    """The read-only viewer application for loaded ``clips``."""
    from aiohttp import web

    from gfnn.web.server import STATIC_DIR

    if not clips:
        raise ValueError("nothing to view: pass at least one file")
    if not (STATIC_DIR / "viewer.html").exists():
        raise FileNotFoundError(f"the viewer page is missing: {STATIC_DIR / 'viewer.html'} (reinstall gfnn)")
    cache: dict[int, bytes] = {}

    async def index(request):
        raise web.HTTPFound("/static/viewer.html" + (f"?{request.query_string}" if request.query_string else ""))

    async def listing(request):
        return web.json_response([c.meta(i) for i, c in enumerate(clips)])

    async def one(request):
        try:
            i = int(request.match_info["index"])
        except ValueError:
            raise web.HTTPNotFound(text="clip index must be an integer") from None
        if not 0 <= i < len(clips):
            raise web.HTTPNotFound(text=f"no clip {i}: there are {len(clips)}")
        if i not in cache:
            import json

            d = clips[i].to_json()
            d["index"] = i
            cache[i] = json.dumps(d, separators=(",", ":")).encode()
        return web.Response(body=cache[i], content_type="application/json")

    app = web.Application(client_max_size=1024)
    app.router.add_get("/", index)
    app.router.add_get("/clips", listing)
    app.router.add_get("/clips/{index}", one)
    app.router.add_static("/static/", STATIC_DIR, show_index=False, follow_symlinks=False)
    return app


def run_viewer(clips: list[ViewClip], host: str = "127.0.0.1", port: int = 8766, print_fn=print) -> None:
    """Serve the viewer for loaded ``clips`` (:func:`load_clip`) until interrupted."""
    from aiohttp import web

    app = create_viewer_app(clips)
    msg = (f"gfnn view: {len(clips)} clip(s); open http://{'127.0.0.1' if host in ('0.0.0.0', '') else host}:"
           f"{port}/ (bound to {host}; Ctrl-C stops)")
    web.run_app(app, host=host, port=port, print=lambda _: print_fn(msg), access_log=None)  # printed once bound
