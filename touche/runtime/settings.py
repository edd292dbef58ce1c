"""Settings dataclasses read from JSON: an unknown key or a bad number is a one-line error.

The fight's parameters, presets and specs are written by hand (a designer copies a JSON file);
a typo must never silently fall back to a default, so every ``from_dict`` goes through
:func:`from_dict` and every number through :func:`check_number`.
"""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any, TypeVar

from touche import ToucheError

T = TypeVar("T")


def from_dict(cls: type[T], d: dict[str, Any], what: str, error: type[Exception] = ToucheError, where: str = "") -> T:
    """``cls(**d)`` after refusing keys that are not fields of ``cls`` (``what`` names them;
    ``where``, when given, starts the message: the file or the section)."""
    at = f"{where}: " if where else ""
    if not isinstance(d, dict):
        raise error(f"{at}{what}s must be a JSON object, not {type(d).__name__}")
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(d) - known)
    if unknown:
        raise error(f"{at}unknown {what} {unknown[0]!r} (known: {', '.join(sorted(known))})")
    try:
        return cls(**d)
    except TypeError as e:
        raise error(f"{at}{what}s: {e}") from None


def check_number(name: str, value: Any, lo: float, hi: float, error: type[Exception] = ToucheError) -> float:
    """``value`` as a float when it is a finite number in [lo, hi]; else ``error`` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or not lo <= value <= hi:
        raise error(f"{name} must be a number in {lo:g}..{hi:g}, not {value!r}")
    return float(value)
