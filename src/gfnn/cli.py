"""The one ``gfnn`` command line (typer).

Each part of the library owns its subcommands in its own ``cli.py`` module
(``gfnn.motion.cli``, ``gfnn.behaviour.cli``, ``gfnn.bench.cli`` ...); this file only
mounts them. Subcommand modules import heavy dependencies (torch, matplotlib) inside
their command functions so that ``gfnn --help`` stays fast. Nothing imports this module.
"""

from __future__ import annotations

import importlib

import typer

app = typer.Typer(
    help="gfnn: grid-functioned neural networks for real-time character animation.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_show_locals=False,
)

# (subcommand, module holding a ``typer.Typer`` named ``app``)
_SUBAPPS: list[tuple[str, str]] = [
    ("model", "gfnn.nn.cli"),
    ("bench", "gfnn.bench.cli"),
    ("motion", "gfnn.motion.cli"),
    ("behaviour", "gfnn.behaviour.cli"),
    ("locomotion", "gfnn.locomotion.cli"),
    ("gesture", "gfnn.gesture.cli"),
    ("sword", "gfnn.sword.cli"),
]

# (command, module, function) mounted as top-level commands
_COMMANDS: list[tuple[str, str, str]] = [
    ("demo", "gfnn.demo", "demo"),
    ("fight", "gfnn.interaction.cli", "fight"),
    ("serve", "gfnn.web.cli", "serve"),
    ("view", "gfnn.web.cli", "view"),
]

# every part is built: a module that fails to import is a broken install, and says so
for _name, _mod in _SUBAPPS:
    app.add_typer(importlib.import_module(_mod).app, name=_name)

for _name, _mod, _fn in _COMMANDS:
    app.command(_name)(getattr(importlib.import_module(_mod), _fn))


def main() -> None:  # console-script entry point
    app()


if __name__ == "__main__":
    main()
