"""Fight presets: the planner's parameters and how the character is animated, as JSON files.

The paper's conditions ship in ``play/presets/`` (``A.json``, ``D.json``, ``C.json``); a
designer copies one, edits it and passes its path wherever a preset name goes::

    {"format": "touche-fight-preset", "version": 1, "name": "D", "description": "...",
     "animation": "network",            # or "clips": condition C, no model
     "planner": {"attack_rate": 0.3, "p_counter": 0.9, "reaction_time": 0.1,
                 "p_abort": 0.9, "close_distance": 1.7}}

``fight`` (optional) holds :class:`touche.runtime.fight.FightConfig` fields (``fade_s``,
``collision`` ...). Unknown keys are errors, so a typo never silently falls back to a default.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from touche import ToucheError
from touche.runtime.bundle import write_json
from touche.runtime.fight import FightConfig
from touche.runtime.planner import PlannerParams

PRESET_DIR = Path(__file__).resolve().parent / "presets"
PRESET_FORMAT = "touche-fight-preset"
PRESET_VERSION = 1
BUILTIN = ("A", "D", "C")
_KEYS = {"format", "version", "name", "description", "animation", "planner", "fight"}


@dataclass(frozen=True)
class Preset:
    name: str
    planner: PlannerParams
    animation: str = "network"
    description: str = ""
    fight: dict[str, Any] = field(default_factory=dict)  # further FightConfig fields

    def fight_config(self, **overrides: Any) -> FightConfig:
        return FightConfig.from_dict({**self.fight, "animation": self.animation, **overrides})

    def with_params(self, **changes: Any) -> Preset:
        """The preset with some planner parameters changed (``None`` values are ignored)."""
        return Preset(self.name, self.planner.replace(**changes), self.animation, self.description, dict(self.fight))

    def to_dict(self) -> dict[str, Any]:
        out = {"format": PRESET_FORMAT, "version": PRESET_VERSION, "name": self.name, "description": self.description,
               "animation": self.animation, "planner": self.planner.to_dict()}
        if self.fight:
            out["fight"] = self.fight
        return out

    @classmethod
    def from_dict(cls, d: Any, source: str = "preset") -> Preset:
        if not isinstance(d, dict):
            raise ToucheError(f"{source}: a preset is a JSON object")
        if d.get("format") != PRESET_FORMAT:
            raise ToucheError(f"{source}: not a fight preset (format={d.get('format')!r}, expected {PRESET_FORMAT!r})")
        if d.get("version") != PRESET_VERSION:
            raise ToucheError(f"{source}: preset version {d.get('version')!r} is not supported")
        bad = sorted(set(d) - _KEYS)
        if bad:
            raise ToucheError(f"{source}: unknown preset key {bad[0]!r} (known: {', '.join(sorted(_KEYS))})")
        try:
            preset = cls(str(d.get("name") or source), PlannerParams.from_dict(d.get("planner") or {}),
                         str(d.get("animation", "network")), str(d.get("description", "")), dict(d.get("fight") or {}))
            preset.fight_config()  # every field checked now, not when the fight starts
        except (ToucheError, TypeError) as e:
            raise ToucheError(f"{source}: {e}") from None
        return preset


def load_preset(name_or_path: str | os.PathLike) -> Preset:
    """A built-in preset by name (A, D, C) or a preset JSON file."""
    text = str(name_or_path)
    path = PRESET_DIR / f"{text}.json" if text in BUILTIN else Path(text)
    if not path.is_file():
        raise ToucheError(f"{text}: no such preset (the built-in ones are {', '.join(BUILTIN)}, or give a JSON file)")
    try:
        d = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as e:
        raise ToucheError(f"{path}: is not valid JSON ({e})") from None
    return Preset.from_dict(d, str(path))


def save_preset(preset: Preset, path: str | os.PathLike) -> Path:
    """Write ``preset`` as JSON (atomically); refuses to write over a built-in preset."""
    path = Path(path)
    if path.resolve().parent == PRESET_DIR:
        raise ToucheError(f"{path}: the built-in presets are not edited in place; save a copy elsewhere")
    write_json(path, preset.to_dict())
    return path
