"""What the trainers' config dataclasses share: typed fields checked on creation, presets.

Each model's config (``trainers/gesture/config.py``, ``trainers/defence/config.py``) is a
dataclass deriving from :class:`Config`. Creating one (directly, from a dict, from a preset
with overrides, or by ``dataclasses.replace``) checks every field against its annotation and
the config's own ranges, so a bad value is one line naming the key: ``gesture config steps
must be int, not 'many'``. Values are normalised on the way in (lists become tuples, whole
numbers given for a float field become floats), so a config read back from JSON equals the
one written.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any, ClassVar, TypeVar

from touche import ToucheError

C = TypeVar("C", bound="Config")


class Config:
    """Mixin of the trainers' config dataclasses (see the module docstring)."""

    LABEL: ClassVar[str] = "training"  # "gesture" / "defence": the first word of every message

    def __post_init__(self) -> None:
        hints = typing.get_type_hints(type(self))
        for f in dataclasses.fields(self):
            setattr(self, f.name, _coerce(getattr(self, f.name), hints[f.name], f"{self.LABEL} config {f.name}"))
        self.check()

    def check(self) -> None:
        """Range checks of the fields (each config adds its own)."""

    def require(self, ok: bool, name: str, rule: str) -> None:
        if not ok:
            raise ToucheError(f"{self.LABEL} config {name} must be {rule}, not {getattr(self, name)!r}")

    def at_least(self, minimum: float, *names: str) -> None:
        for name in names:
            self.require(getattr(self, name) >= minimum, name, f"at least {minimum:g}")

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON types (tuples as lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls: type[C], d: dict[str, Any]) -> C:
        if not isinstance(d, dict):
            raise ToucheError(f"a {cls.LABEL} config is a JSON object, not {type(d).__name__}")
        unknown = sorted(set(d) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise ToucheError(f"unknown {cls.LABEL} config keys: {', '.join(unknown)}")
        return cls(**d)


def from_preset(cls: type[C], presets: dict[str, dict[str, Any]], name: str, overrides: dict[str, Any]) -> C:
    """Preset ``name`` of ``presets`` with ``overrides`` (any field) merged over it."""
    if name not in presets:
        raise ToucheError(f"unknown preset {name!r}; presets are {', '.join(presets)}")
    return cls.from_dict({**presets[name], **overrides})


def _coerce(value: Any, hint: Any, what: str) -> Any:
    """``value`` checked against the annotation ``hint`` (bool, int, float, str, tuples, dicts, X | None)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (types.UnionType, typing.Union):
        if value is None and type(None) in args:
            return None
        (hint,) = [a for a in args if a is not type(None)]
        origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is tuple:
        fixed = not (len(args) == 2 and args[1] is Ellipsis)
        if not isinstance(value, (list, tuple)) or (fixed and len(value) != len(args)):
            raise ToucheError(f"{what} must be a list of {len(args) if fixed else 'any number of'} {_name(args[0])}, not {value!r}")
        return tuple(_coerce(v, args[i] if fixed else args[0], what) for i, v in enumerate(value))
    if origin is dict:
        if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
            raise ToucheError(f"{what} must be a JSON object, not {value!r}")
        return {k: _coerce(v, args[1], f"{what}.{k}") for k, v in value.items()}
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if hint is float and number:
        return float(value)
    if (hint is int and number and isinstance(value, int)) or (hint in (str, bool) and isinstance(value, hint)):
        return value
    raise ToucheError(f"{what} must be {_name(hint)}, not {value!r}")


def _name(hint: Any) -> str:
    return getattr(hint, "__name__", str(hint))
