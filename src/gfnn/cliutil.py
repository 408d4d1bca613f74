"""Shared pieces of the ``gfnn`` subcommands (CLI modules only import this; nothing else does)."""

from __future__ import annotations

from typing import NoReturn

import typer

__all__ = ["fail"]


def fail(msg: str) -> NoReturn:
    """Print ``msg`` (what went wrong and what to fix) to stderr and exit with code 2."""
    typer.echo(msg, err=True)
    raise typer.Exit(2)
