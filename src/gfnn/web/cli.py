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


def serve(
    host: str = typer.Option("127.0.0.1", help="address to bind (0.0.0.0 exposes the server to your network)"),
    port: int = typer.Option(8765, help="TCP port"),
    gesture_model: Optional[Path] = typer.Option(None, "--gesture-model",
                                                 help="gesture recogniser (.json); default: the shipped model"),
    sword_model: Optional[Path] = typer.Option(None, "--sword-model",
                                               help="defence animation model (.json); default: the shipped model"),
    max_fights: int = typer.Option(2, help="fights served at once (2 run exactly in real time on a 2-core "
                                           "machine: docs/results/live_server.md)"),
) -> None:
    """Serve the live sword fight: open the printed address in a browser (WebXR headset or mouse)."""
    try:
        from gfnn.web.server import run
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.startswith("aiohttp"):
            _fail("gfnn serve needs the web extra: pip install 'gfnn[web]'")
        raise
    from gfnn.gesture.runtime import load_gesture_model
    from gfnn.interaction.cli import DEFAULT_GESTURE, DEFAULT_SWORD
    from gfnn.runtime.threads import set_blas_threads

    set_blas_threads(1)  # a real-time loop of small GEMVs: one BLAS thread (6x faster under load)
    from gfnn.io.modelfile import ModelFileError
    from gfnn.runtime import load_runtime

    if not 0 < port < 65536:
        _fail(f"--port must be in 1-65535, got {port}")
    if max_fights < 1:
        _fail(f"--max-fights must be >= 1, got {max_fights}")
    models = []
    for opt, given, default, loader, train in (
            ("--gesture-model", gesture_model, DEFAULT_GESTURE, load_gesture_model, "gfnn gesture train"),
            ("--sword-model", sword_model, DEFAULT_SWORD, load_runtime, "gfnn sword train")):
        path = given if given is not None else default
        if given is None and not path.exists():
            typer.echo(f"note: no default model at {path}: only condition C can be played "
                       f"(pass {opt}; train one with `{train}`)", err=True)
            models.append(None)
            continue
        try:
            models.append(loader(path))
        except (ModelFileError, OSError, ValueError) as exc:
            _fail(f"{opt}: cannot load {path}: {exc}\n(pass a model written by `{train}`)")
    try:
        run(host, port, models[0], models[1], max_fights=max_fights, print_fn=typer.echo)
    except OSError as exc:
        _fail(f"cannot listen on {host}:{port}: {exc} (is another server running? pass --port)")


def view(
    files: list[Path] = typer.Argument(..., help="BVH files or sword takes (.npz) to play side by side"),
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
    try:
        clips = [load_clip(f, units) for f in files]
    except (ValueError, OSError) as exc:
        _fail(f"cannot view: {exc}")
    try:
        run_viewer(clips, host, port, print_fn=typer.echo)
    except FileNotFoundError as exc:
        _fail(str(exc))
    except OSError as exc:
        _fail(f"cannot listen on {host}:{port}: {exc} (is another server running? pass --port)")
