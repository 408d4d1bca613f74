"""``gfnn serve``: the live fight in a browser or a VR headset (``docs/live.md``), and
``gfnn view``: motion files played in the browser (:mod:`gfnn.web.viewer`).

    gfnn serve [--host 127.0.0.1] [--port 8765] [--gesture-model M.json] [--sword-model M.json]
               [--max-fights 2]
    gfnn view FILE [FILE ...] [--host 127.0.0.1] [--port 8766] [--units auto|cm|m]

Needs the ``[web]`` extra (aiohttp). Models default to the files shipped in
``gfnn/interaction/models/`` (as ``gfnn fight``). Errors exit with code 2 and say what to fix.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from gfnn.cliutil import fail as _fail
from gfnn.cliutil import listen_error


def serve(
    host: str = typer.Option("127.0.0.1", help="address to bind (0.0.0.0 exposes the server to your network)"),
    port: int = typer.Option(8765, help="TCP port"),
    gesture_model: Optional[Path] = typer.Option(None, "--gesture-model",
                                                 help="gesture recogniser (.json); default: the shipped model"),
    sword_model: Optional[Path] = typer.Option(None, "--sword-model",
                                               help="defence animation model (.json); default: the shipped model"),
    max_fights: int = typer.Option(2, help="fights served at once (2 run exactly in real time on a 2-core "
                                           "machine: docs/results/live_server.md)"),
    machine: str = typer.Option("sword_fighting", help="behaviour machine of every A/D fight: a shipped name or "
                                "your .toml/.json (it needs presets A and D: docs/behaviour.md)"),
) -> None:
    """Serve the live sword fight: open the printed address in a browser (WebXR headset or mouse)."""
    try:
        from gfnn.web.server import run
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.startswith("aiohttp"):
            _fail("gfnn serve needs the web extra: pip install 'gfnn[web]'")
        raise
    from gfnn.interaction.cli import load_fight_machine, load_fight_models
    from gfnn.runtime.threads import set_blas_threads

    set_blas_threads(1)  # a real-time loop of small GEMVs: one BLAS thread (6x faster under load)

    if not 0 < port < 65536:
        _fail(f"--port must be in 1-65535, got {port}")
    if max_fights < 1:
        _fail(f"--max-fights must be >= 1, got {max_fights}")
    machine = load_fight_machine(machine, ["A", "D"])
    gesture, sword = load_fight_models(gesture_model, sword_model)
    try:
        run(host, port, gesture, sword, max_fights=max_fights, print_fn=typer.echo, machine=machine)
    except OSError as exc:
        _fail(listen_error(host, port, exc))


_MAX_VIEW_CLIPS = 32   # side by side in one page


def view(
    files: list[Path] = typer.Argument(..., help="BVH files or sword takes (.npz) to play side by side; a folder "
                                                "stands for its .bvh and .npz files"),
    host: str = typer.Option("127.0.0.1", help="address to bind"),
    port: int = typer.Option(8766, help="TCP port"),
    units: str = typer.Option("auto", help="auto (metres when the first frame is under 10 units), cm or m"),
) -> None:
    """Play motion files in the browser: timeline, speed, frame stepping, several clips side by side."""
    try:
        import aiohttp  # noqa: F401
    except ModuleNotFoundError:
        _fail("gfnn view needs the web extra: pip install 'gfnn[web]'")
    from gfnn.web.viewer import load_clip, run_viewer

    if units not in ("auto", "cm", "m"):
        _fail(f"--units must be auto, cm or m, got {units!r}")
    if not 0 < port < 65536:
        _fail(f"--port must be in 1-65535, got {port}")
    paths: list[tuple[Path, bool]] = []          # (file, named on the command line)
    for f in files:
        if f.is_dir():
            inside = sorted(q for q in f.iterdir() if q.suffix.lower() in (".bvh", ".npz") and q.is_file())
            if not inside:
                _fail(f"cannot view: {f}: a folder with no .bvh or .npz files")
            paths.extend((q, False) for q in inside)
        else:
            paths.append((f, True))
    if len(paths) > _MAX_VIEW_CLIPS:
        _fail(f"cannot view: {len(paths)} clips; at most {_MAX_VIEW_CLIPS} play side by side (name the files)")
    clips = []
    for f, named in paths:
        try:
            clips.append(load_clip(f, units))
        except (ValueError, OSError) as exc:
            if named:
                _fail(f"cannot view: {exc}")
            typer.echo(f"warning: skipped {f}: {exc}", err=True)   # a folder's other files (e.g. labels)
    if not clips:
        _fail(f"cannot view: none of the {len(paths)} files in {', '.join(map(str, files))} is a clip")
    try:
        run_viewer(clips, host, port, print_fn=typer.echo)
    except FileNotFoundError as exc:
        _fail(str(exc))
    except OSError as exc:
        _fail(listen_error(host, port, exc))
