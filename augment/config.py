"""The one config of the augmentations: ``augment/defaults.toml`` overlaid by a user file.

A config is a plain dict ``{perturbation: {key: value}}`` with the sections and keys of
``defaults.toml``; ranges are ``[low, high]`` lists. :func:`load_config` validates it and
names the file and the key of any problem.
"""

from __future__ import annotations

import copy
import functools
import json
import math
import tomllib
from pathlib import Path
from typing import Any

from touche import ToucheError

DEFAULTS_PATH = Path(__file__).with_name("defaults.toml")
ORDER = ("speed", "scale", "trajectory", "height", "orientation")
_INT_KEYS = {"components"}
_MAX_COMPONENTS = 8


class AugmentConfigError(ToucheError):
    """A config file that cannot be used, with the file and the problem named."""

    def __init__(self, path: str | Path, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


def _read(path: Path) -> dict[str, Any]:
    if not path.exists():
        raise AugmentConfigError(path, "no such file")
    if path.is_dir():
        raise AugmentConfigError(path, "is a folder, not a config file")
    text = path.read_text(encoding="utf-8")
    try:
        data = json.loads(text) if path.suffix.lower() == ".json" else tomllib.loads(text)
    except (ValueError, tomllib.TOMLDecodeError) as e:
        kind = "JSON" if path.suffix.lower() == ".json" else "TOML"
        raise AugmentConfigError(path, f"is not valid {kind}: {e}") from None
    if not isinstance(data, dict):
        raise AugmentConfigError(path, "must hold a table of perturbations")
    return data


@functools.cache
def _defaults() -> dict[str, dict[str, Any]]:
    return validate(_read(DEFAULTS_PATH), DEFAULTS_PATH)


def default_config() -> dict[str, dict[str, Any]]:
    """The defaults of ``defaults.toml`` (a fresh copy)."""
    return copy.deepcopy(_defaults())


def load_config(path: str | Path | None = None) -> dict[str, dict[str, Any]]:
    """The defaults, with the sections and keys of ``path`` (TOML or JSON) overriding them."""
    cfg = default_config()
    if path is None:
        return cfg
    path = Path(path)
    user = _read(path)
    for section, values in user.items():
        if section not in cfg:
            raise AugmentConfigError(path, f"unknown section [{section}] (known: {', '.join(ORDER)})")
        if not isinstance(values, dict):
            raise AugmentConfigError(path, f"[{section}] must be a table of keys")
        for key, value in values.items():
            if key not in cfg[section]:
                raise AugmentConfigError(path, f"unknown key {section}.{key} (known: {', '.join(cfg[section])})")
            cfg[section][key] = value
    return validate(cfg, path)


def validate(cfg: dict[str, Any], path: str | Path) -> dict[str, dict[str, Any]]:
    """Check types and ranges; return a normalised copy (ranges as [float, float])."""
    out: dict[str, dict[str, Any]] = {}
    for section in ORDER:
        if section not in cfg or not isinstance(cfg[section], dict):
            raise AugmentConfigError(path, f"lacks section [{section}]")
        sec: dict[str, Any] = {}
        for key, value in cfg[section].items():
            where = f"{section}.{key}"
            if key == "enabled":
                if not isinstance(value, bool):
                    raise AugmentConfigError(path, f"{where} must be true or false, not {value!r}")
                sec[key] = value
            elif key in _INT_KEYS:
                if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= _MAX_COMPONENTS:
                    raise AugmentConfigError(path, f"{where} must be an integer in 0..{_MAX_COMPONENTS}, not {value!r}")
                sec[key] = value
            else:
                ok = (
                    isinstance(value, (list, tuple))
                    and len(value) == 2
                    and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
                )
                if not ok:
                    raise AugmentConfigError(path, f"{where} must be a range [low, high] of two numbers, not {value!r}")
                lo, hi = float(value[0]), float(value[1])
                if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                    raise AugmentConfigError(path, f"{where} = {list(value)}: low must be finite and not above high")
                sec[key] = [lo, hi]
        out[section] = sec
    _check_bounds(out, path)
    return out


def _check_bounds(cfg: dict[str, dict[str, Any]], path: str | Path) -> None:
    """Ranges that would break a stream (a non-positive rate or scale) are refused."""
    positive = {("speed", "factor"), ("scale", "factor")}
    non_negative = {("speed", "wobble"), ("speed", "wobble_hz"), ("trajectory", "amplitude_m"), ("trajectory", "frequency_hz")}
    for section, key in positive:
        lo, _ = cfg[section][key]
        if lo <= 0:
            raise AugmentConfigError(path, f"{section}.{key} must stay above 0 (low is {lo})")
    for section, key in non_negative:
        lo, _ = cfg[section][key]
        if lo < 0:
            raise AugmentConfigError(path, f"{section}.{key} must not be negative (low is {lo})")
    if cfg["speed"]["wobble"][1] > 1.0:
        raise AugmentConfigError(path, "speed.wobble above 1.0 would swing the rate by more than e times")
