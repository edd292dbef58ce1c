"""Shared dispatch of ``touche train|evaluate|export MODEL``: one sub-parser per model module."""

from __future__ import annotations

import importlib

MODEL_MODULES = ("gesture", "defence", "all")


def register_model_commands(sub, verb: str, doc: str | None) -> None:
    help_text = (doc or "").strip().splitlines()[0].replace("``", "")
    p = sub.add_parser(verb, help=help_text.split(": ", 1)[-1], description=doc)
    models = p.add_subparsers(dest="model", metavar="MODEL")
    found = False
    for name in MODEL_MODULES:
        try:
            module = importlib.import_module(f"studio.commands._{name}")
        except ModuleNotFoundError as e:
            if e.name != f"studio.commands._{name}":
                raise
            continue
        register = getattr(module, f"register_{verb}", None)
        if register is not None:
            register(models)
            found = True
    if not found:
        p.set_defaults(func=lambda args: p.error(f"no model supports {verb} in this installation"))
    else:
        p.set_defaults(func=lambda args: p.print_help() or 2)
