"""Options shared by several subcommands."""

from __future__ import annotations

import json

from touche import ToucheError


def parse_key_values(items: list[str], option: str) -> dict:
    """``["a=1", "b=x"]`` -> ``{"a": 1, "b": "x"}``: values are JSON when they parse as JSON."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise ToucheError(f"{option} {item!r}: expected KEY=VALUE")
        try:
            out[key.strip()] = json.loads(value)
        except ValueError:
            out[key.strip()] = value
    return out


def add_training_arguments(p, *, seed_help: str, threads_default: int | None, threads_help: str) -> None:
    """The options every ``touche train MODEL`` shares (after its data argument)."""
    p.add_argument("--out", required=True, help="run folder: checkpoints, log.jsonl, the model bundle")
    p.add_argument("--preset", default="quick", choices=["quick", "paper", "smoke"], help="training preset (default: quick)")
    p.add_argument("--steps", type=int, help="override the preset's number of steps")
    p.add_argument("--seed", type=int, help=seed_help)
    p.add_argument("--threads", type=int, default=threads_default, help=threads_help)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override any config field (JSON value), repeatable")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
