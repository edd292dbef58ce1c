"""What a fight's heads-up display says, Qt-free and opencv-free: one line per event, the colours.

Shared by the headless video (:mod:`play.render`) and the Play page (:mod:`play.ui`), so both
describe an event and colour a state or a contact the same way. Colours are RGB 0-255.
"""

from __future__ import annotations

from typing import Any

from touche.data.schema import CLASSES

# the events a HUD lists (the others are in the log): contacts, the planner's decisions
HUD_TYPES = ("block", "clash", "hit", "attack", "abort", "state", "params")
CONTACT_TYPES = ("block", "clash", "hit")  # events with a contact point: the flashes
STATE_RGB = {"approach": (170, 170, 170), "defend": (60, 160, 230), "attack": (230, 60, 60)}
CONTACT_RGB = {"block": (80, 220, 80), "clash": (240, 220, 60), "hit": (255, 60, 60)}
PARAMS = ("attack_rate", "p_counter", "reaction_time", "p_abort")  # the designer's four, in the paper's order
PARAM_SHORT = {"attack_rate": "rate", "p_counter": "counter", "reaction_time": "reaction", "p_abort": "abort"}


def class_text(label: int) -> str:
    return CLASSES[int(label)].replace("_", "-") if label else "none"


def describe_event(e: dict[str, Any]) -> str:
    """A short line for one event of the log (``docs/play.md``, "Events")."""
    kind = e.get("type")
    if kind == "attack":
        return f"attack {class_text(int(e.get('direction', 0)))} ({e.get('reason')})"
    if kind == "state":
        return f"{e.get('from')} -> {e.get('to')} ({e.get('reason')})"
    if kind == "block":
        return "blocked the player's strike" if e.get("attacker") == "player" else "parried the character's attack"
    if kind == "clash":
        return "blades clashed"
    if kind == "hit":
        return f"hit by the {e.get('attacker')} on {e.get('target')}"
    if kind == "abort":
        return f"attack aborted ({e.get('reason')})"
    if kind == "params":
        return "parameters " + ", ".join(f"{PARAM_SHORT[k]} {float(e[k]):g}" for k in PARAMS if k in e)
    return str(kind)
