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
    epilog="Errors: bad input exits 2 with a message naming the file, field or option to fix; an error gfnn "
           "did not check for prints one line and exits 1 (set GFNN_TRACEBACK=1 to see its traceback).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,      # main() turns an unexpected error into one line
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


def main() -> None:
    """Console-script entry point. Errors gfnn checks for exit 2 with a message (``cliutil.fail``);
    one it did not expect exits 1 with a single line naming it, not a traceback (set
    ``GFNN_TRACEBACK=1`` to see where it happened, for a report)."""
    import os
    import sys

    try:
        app()
    except KeyboardInterrupt:
        print("gfnn: interrupted", file=sys.stderr)
        sys.exit(130)
    except Exception as exc:                       # SystemExit (typer's exits) is not an Exception
        if os.environ.get("GFNN_TRACEBACK"):
            raise
        what = " ".join(str(exc).split())[:400] or "(no message)"
        print(f"gfnn: unexpected {type(exc).__name__}: {what}\n  gfnn did not check for this: please report it "
              "with the command line (GFNN_TRACEBACK=1 shows where it happened)", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
