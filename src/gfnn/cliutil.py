"""Shared pieces of the ``gfnn`` subcommands (CLI modules only import this; nothing else does)."""

from __future__ import annotations

import contextlib
import warnings
from pathlib import Path
from typing import Iterator, NoReturn

import typer

__all__ = ["fail", "refuse_to_replace", "load_machine_or_fail", "listen_error", "note_no_validation", "loss_text",
           "warnings_as_lines", "int_list", "output_file", "raw_export", "FORCE"]

FORCE = typer.Option(False, help="train afresh into an --out that already holds a trained model "
                                 "(its checkpoints are removed, its model replaced at the end)")


def fail(msg: str) -> NoReturn:
    """Print ``msg`` (what went wrong and what to fix) to stderr and exit with code 2."""
    typer.echo(msg, err=True)
    raise typer.Exit(2)


def refuse_to_replace(*folders: Path, resume: bool, force: bool) -> None:
    """Stop (exit 2) before a training overwrites a finished run: a folder holding ``model.json``
    needs ``--resume`` (continue it) or ``--force`` (start again over it)."""
    if resume or force:
        return
    for out in folders:
        if (Path(out) / "model.json").is_file():
            fail(f"{out} already holds a trained model (model.json): pass --resume to continue its run, "
                 "--force to train afresh over it, or choose another --out")


def note_no_validation(val, val_fraction: float, takes) -> None:
    """Say on stderr, before training, that ``--val-fraction`` held out no take."""
    if not val:
        typer.echo(f"no validation takes: --val-fraction {val_fraction} of {takes} take(s) holds out none "
                   "(the run reports training loss only)", err=True)


def output_file(path: Path | None, opt: str, *suffixes: str) -> None:
    """Stop (exit 2) before any work, not after it, when ``path`` (a file a command will write;
    ``None``: not asked for) is an existing folder, does not end in one of ``suffixes`` (when
    given), or cannot be written: a trial file is made and removed beside it (permission bits
    alone do not tell, e.g. under /proc), creating its folder."""
    import tempfile

    if path is None:
        return
    path = Path(path)
    if path.is_dir():
        fail(f"{opt} {path}: a folder; give the file to write (e.g. {path / ('out' + (suffixes[0] if suffixes else ''))})")
    if suffixes and path.suffix.lower() not in suffixes:
        listed = ", ".join(suffixes[:-1]) + (" or " if len(suffixes) > 1 else "") + suffixes[-1]
        fail(f"{opt} {path}: the file must end in {listed}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path.parent, prefix=f".{path.name}.", suffix=".probe"):
            pass
    except OSError as exc:
        fail(f"{opt} {path}: cannot write there ({exc.strerror or exc})")


def raw_export(export, model: Path, out: Path, float16: bool) -> dict:
    """Run a raw ``.bin`` exporter (``export(model, out, float16=)`` returning the manifest path:
    :func:`gfnn.io.export_bin`, :func:`gfnn.gesture.export.export_gesture_bin`) into the folder
    ``out`` and return the manifest; a file at ``out``, a bad model or an unwritable folder
    stop with exit 2. Prints ``wrote ...`` with the files' sizes."""
    import json

    from gfnn.io.modelfile import ModelFileError

    if out.exists() and not out.is_dir():
        fail(f"--out {out}: a file; give the folder to write the .bin files and manifest.json into")
    try:
        path = export(model, out, float16=float16)
    except ModelFileError as exc:
        fail(str(exc))
    except OSError as exc:
        fail(f"--out {out}: cannot write ({exc.strerror or exc})")
    man = json.loads(path.read_text())
    sizes = ", ".join(f"{f} {v['bytes']:,} B" for f, v in man["files"].items())
    typer.echo(f"wrote {path} ({len(man['tensors'])} tensors; {sizes})")
    return man


def int_list(text: str, what: str, *, positive: bool = True, sizes: bool = True) -> tuple[int, ...]:
    """``"512,512"`` or (``sizes``) ``"3x3"`` -> ``(512, 512)`` / ``(3, 3)``; any piece that is not
    an integer (``"8,x"``, ``"5,"``) is a usage error naming the option (exit 2), never silently
    dropped. ``positive=False`` admits 0 (seeds)."""
    import re

    pieces = re.split(r"\s*[,x]\s*" if sizes else r"\s*,\s*", text.strip())
    try:
        vals = tuple(int(p) for p in pieces)
    except ValueError:
        raise typer.BadParameter(f"{what}: expected comma-separated integers, got {text!r}") from None
    if min(vals) < (1 if positive else 0):
        raise typer.BadParameter(f"{what}: expected {'positive' if positive else 'non-negative'} integers, got {text!r}")
    return vals


def loss_text(loss) -> str:
    """A loss for a summary line: 4 decimals, or ``none`` (no validation set)."""
    return "none" if loss is None else f"{loss:.4f}"


@contextlib.contextmanager
def warnings_as_lines() -> Iterator[None]:
    """Print the warnings raised inside as ``warning: ...`` lines on stderr (each one, once it
    is done; also when the block fails), not as Python's ``file:line: Category:`` text."""
    with warnings.catch_warnings(record=True) as ws:
        warnings.simplefilter("always")
        try:
            yield
        finally:
            for w in ws:
                typer.echo(f"warning: {w.message}", err=True)


def load_machine_or_fail(machine: str, what: str = ""):
    """A behaviour machine (shipped name or file), its load warnings printed as ``warning: ...``
    lines; a file that cannot be used prints every problem (prefixed by ``what``) and exits 2."""
    from gfnn.behaviour.machine import MachineError, load_machine

    with warnings_as_lines():
        try:
            return load_machine(machine)
        except (MachineError, FileNotFoundError) as exc:
            fail(f"{what}{exc}")


def listen_error(host: str, port: int, exc: OSError) -> str:
    """What to say when a server cannot bind: a port in use, or an address this machine lacks."""
    import errno
    import socket

    if isinstance(exc, socket.gaierror) or exc.errno in (errno.EADDRNOTAVAIL, errno.EAFNOSUPPORT):
        hint = "no such address on this machine: check --host (127.0.0.1, or 0.0.0.0 for every interface)"
    elif exc.errno in (errno.EADDRINUSE, errno.EACCES):
        hint = "is another server running? pass --port" if exc.errno == errno.EADDRINUSE else \
            "ports below 1024 need privileges: pass --port"
    else:
        hint = "check --host and --port"
    return f"cannot listen on {host}:{port}: {exc} ({hint})"
