"""``touche``: one command line for every stage.

Each subcommand lives in its own module under ``studio/commands/`` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` (called with the parsed
arguments, returning an exit code). Heavy imports (torch, Qt) happen inside ``func`` so that
``touche --help`` stays fast and works without the optional extras.

Errors meant for the user (:class:`touche.ToucheError`, missing files) print one line on
stderr and exit with status 2; never a traceback. The line is escaped
(:func:`touche.data.names.printable`): a name from a file cannot break it in two or spoof it.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

import studio.commands as _commands
from touche import ToucheError, __version__
from touche.data.names import printable


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="touche",
        description="Touché Studio: record, import, curate, augment, train and play "
        "data-driven VR sword fighting.",
    )
    parser.add_argument("--version", action="version", version=f"touche-studio {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(_commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"studio.commands.{info.name}")
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except ToucheError as e:
        print(f"touche {args.command}: error: {printable(e)}", file=sys.stderr)
        return 2
    except (FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError, FileExistsError) as e:
        print(f"touche {args.command}: error: {printable(e.filename or '')}: {e.strerror}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"touche {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
