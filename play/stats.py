"""A fight's statistics, computed from its events only (so the log and ``stats.json`` agree).

| key | what it counts |
| --- | --- |
| ``player_swings`` | swings of the player's blade (``strike`` events by the player: strikes, parries, guard changes) |
| ``player_strikes`` | the swings that were strikes: recognised as one (the recogniser's class held for a few frames during the swing), or reaching the character's body unblocked; a parry or a guard change is not a strike |
| ``blocked`` | strikes the defending character's blade stopped |
| ``clashed`` | strikes that met the blade of an attacking character |
| ``player_hits`` | strikes hitting the character's body (at most one hit per strike) |
| ``reached`` | strikes that reached the character: blocked, hit, or passing within the reach margin unblocked |
| ``block_rate`` | ``blocked / reached`` (null without a strike that reached) |
| ``character_hits`` | the character's attacks that hit the player |
| ``parried`` | the character's attacks the player's blade blocked |
| ``attacks``, ``counters`` | the character's attacks, and those that were counterattacks |
| ``aborts`` | attacks aborted (``aborts_by_reason``: ``hit_by_player``, ``player_attacking``) |
| ``attack_rate_measured`` | RandomTimer attacks per second of Defend (the parameter ``attack_rate`` measured) |
| ``attacks_per_defend_s`` | every attack (timer and counter) per second of Defend |
| ``counter_same_direction`` | share of counters in the direction of the player's strike they answer |
| ``mean_reaction_s`` | mean time from the end of the player's strike to the counter it caused |
| ``recognised_strikes`` | strikes the recogniser saw end (complete) |
| ``seconds_per_state`` | seconds spent in approach, defend, attack |
| ``frames``, ``seconds``, ``wall_s``, ``realtime_factor`` | from the ``end`` event: frames stepped, fight time, wall-clock time, fight time / wall time |

``wall_s`` and ``realtime_factor`` depend on the machine; everything else is a function of the
events, so the same seed gives the same values.
"""

from __future__ import annotations

from typing import Any

from touche.runtime.planner import STATES

TIMING_KEYS = ("wall_s", "realtime_factor")
REACHED = ("blocked", "hit", "unblocked")  # outcomes of a strike that reached the character
BODY = ("hit", "unblocked")  # an unrecognised swing that reached the body is a strike all the same


def fight_stats(events: list[dict[str, Any]]) -> dict[str, Any]:
    """Statistics of a fight from its events (see the module docstring)."""
    by: dict[str, list[dict[str, Any]]] = {}
    for e in events:
        by.setdefault(e.get("type", ""), []).append(e)
    swings = [e for e in by.get("strike", []) if e.get("attacker") == "player"]
    strikes = [e for e in swings if e.get("recognised") or e.get("outcome") in BODY]
    theirs = [e for e in by.get("strike", []) if e.get("attacker") == "character"]
    outcome = lambda rows, o: sum(1 for e in rows if e.get("outcome") == o)  # noqa: E731
    blocked, hits = outcome(strikes, "blocked"), outcome(strikes, "hit")
    reached = sum(1 for e in strikes if e.get("outcome") in REACHED)
    attacks = by.get("attack", [])
    counters = [e for e in attacks if e.get("reason") == "counter"]
    aborts = by.get("abort", [])
    end = (by.get("end") or [{}])[-1]
    per_state = seconds_per_state(by.get("state", []), float(end.get("t", _last_time(events))))
    defend_s = per_state["defend"]
    timer = sum(1 for e in attacks if e.get("reason") == "timer")
    return {
        "player_strikes": len(strikes),
        "player_swings": len(swings),
        "clashed": outcome(strikes, "clashed"),
        "blocked": blocked,
        "player_hits": hits,
        "reached": reached,
        "block_rate": _ratio(blocked, reached),
        "character_hits": sum(1 for e in by.get("hit", []) if e.get("attacker") == "character"),
        "parried": outcome(theirs, "blocked"),
        "attacks": len(attacks),
        "counters": len(counters),
        "aborts": len(aborts),
        "aborts_by_reason": {r: sum(1 for e in aborts if e.get("reason") == r) for r in ("hit_by_player", "player_attacking")},
        "attack_rate_measured": _ratio(timer, defend_s),
        "attacks_per_defend_s": _ratio(len(attacks), defend_s),
        "counter_same_direction": _ratio(sum(1 for e in counters if e.get("direction") == e.get("player_direction")), len(counters)),
        "mean_reaction_s": _mean([e["reaction_s"] for e in counters if "reaction_s" in e]),
        "recognised_strikes": sum(1 for e in by.get("gesture", []) if e.get("kind") == "end" and e.get("complete")),
        "seconds_per_state": {k: round(v, 4) for k, v in per_state.items()},
        "frames": int(end.get("frames", 0)),
        "seconds": end.get("t"),
        "wall_s": end.get("wall_s"),
        "realtime_factor": end.get("realtime_factor"),
    }


def seconds_per_state(state_events: list[dict[str, Any]], t_end: float) -> dict[str, float]:
    """Time in each planner state, from the ``state`` transitions (the fight starts in approach)."""
    out = dict.fromkeys(STATES, 0.0)
    state, since = STATES[0], 0.0
    for e in state_events:
        out[state] += float(e["t"]) - since
        state, since = e["to"], float(e["t"])
    out[state] += max(0.0, t_end - since)
    return out


def without_timing(stats: dict[str, Any]) -> dict[str, Any]:
    """The stats without the machine-dependent keys (to compare two runs)."""
    return {k: v for k, v in stats.items() if k not in TIMING_KEYS}


def _ratio(a: float, b: float) -> float | None:
    return round(a / b, 4) if b else None


def _mean(xs: list[float]) -> float | None:
    return round(sum(xs) / len(xs), 4) if xs else None


def _last_time(events: list[dict[str, Any]]) -> float:
    return max((float(e.get("t", 0.0)) for e in events), default=0.0)
