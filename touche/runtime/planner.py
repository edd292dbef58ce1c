"""The behaviour planner: the state machine of the paper's Figure 2, seeded and Qt-free.

States and transitions (paper, "Behaviour Planning")::

    Approach --IsClose--> Defend
    Defend --RandomTimer--> Attack            (a random direction)
    Defend --PlayerAttacked [p_counter]--> Attack, after a reaction delay, in the direction
                                           of the player's strike (the unguarded side)
    Attack --AttackFinished--> Defend
    Attack --HitByPlayer--> Defend            (always)
    Attack --PlayerAttacking [p_abort]--> Defend

- ``RandomTimer``: on entering Defend, and again whenever a player's strike is recognised,
  the wait is drawn from an exponential with mean ``1 / attack_rate``. The exponential is
  memoryless, so restarting it keeps timer attacks a Poisson process of rate ``attack_rate``
  over the time spent in Defend.
- ``PlayerAttacked``: a recognised strike *ends* (complete) while defending; with probability
  ``p_counter`` a counterattack is planned after a delay drawn from an exponential with mean
  ``reaction_time``. One counter is pending at a time; leaving Defend drops it.
- ``PlayerAttacking``: a recognised strike *begins* while attacking; the attack is aborted
  with probability ``p_abort``.

The planner only decides; the animation reports ``attack_finished`` and the collision
``hit_by_player``. Every decision is returned as a JSON-ready event (``dict``) with the time.
Randomness comes from one ``numpy.random.Generator``: the same seed and the same inputs give
the same events.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from touche import ToucheError
from touche.runtime.settings import check_number, from_dict

APPROACH, DEFEND, ATTACK = "approach", "defend", "attack"
STATES = (APPROACH, DEFEND, ATTACK)
N_DIRECTIONS = 8  # strike classes 1..8 (touche.data.schema.CLASSES)
ABORTS = ("hit_by_player", "player_attacking")  # the reasons an attack is aborted


class PlannerError(ToucheError):
    """Parameters a planner cannot run with (the message names the field)."""


@dataclass(frozen=True)
class PlannerParams:
    """The designer's parameters of Figure 2 (units: 1/s, probability, s, m)."""

    attack_rate: float = 0.5  # RandomTimer: mean attacks per second of Defend
    p_counter: float = 0.5  # PlayerAttacked: probability of a counterattack
    reaction_time: float = 0.3  # mean delay from the end of the player's strike to the counter (s)
    p_abort: float = 0.5  # PlayerAttacking: probability of aborting an attack
    close_distance: float = 1.7  # IsClose: character root to the player's head, on the floor (m)

    def __post_init__(self) -> None:
        limits = {"attack_rate": (0.0, 100.0), "p_counter": (0.0, 1.0), "reaction_time": (0.0, 60.0),
                  "p_abort": (0.0, 1.0), "close_distance": (0.1, 20.0)}
        for name, (lo, hi) in limits.items():
            object.__setattr__(self, name, check_number(name, getattr(self, name), lo, hi, PlannerError))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PlannerParams:
        return from_dict(cls, d, "planner parameter", PlannerError)

    def to_dict(self) -> dict[str, float]:
        return asdict(self)

    def replace(self, **changes: Any) -> PlannerParams:
        """These parameters with some changed (``None`` values are ignored; unknown names are errors)."""
        return PlannerParams.from_dict({**self.to_dict(), **{k: v for k, v in changes.items() if v is not None}})


class BehaviourPlanner:
    """Figure 2 driven one input frame at a time by :meth:`update`."""

    def __init__(self, params: PlannerParams, rng: np.random.Generator) -> None:
        self.params = params
        self.rng = rng
        self.state = APPROACH
        self.since = 0.0  # time the current state was entered
        self.attack: dict[str, Any] | None = None  # the attack being performed
        self._timer_due = math.inf
        self._counter: dict[str, Any] | None = None  # pending: due, direction, strike_end

    # --- parameters ----------------------------------------------------------------------
    def set_params(self, params: PlannerParams, t: float) -> None:
        """New parameters from time ``t`` on; a running RandomTimer is redrawn at the new rate."""
        rate_changed = params.attack_rate != self.params.attack_rate
        self.params = params
        if rate_changed and self.state == DEFEND:
            self._draw_timer(t)

    # --- the state machine ---------------------------------------------------------------
    def update(
        self,
        t: float,
        *,
        distance: float,
        strikes_begun: list[int] = (),
        strikes_ended: list[int] = (),
        hit_by_player: bool = False,
        attack_finished: bool = False,
    ) -> list[dict[str, Any]]:
        """One frame at time ``t``: the recognised strikes that began / ended (class indices),
        whether the player hit the character and whether the attack clip finished. Returns
        the events of the decisions taken."""
        events: list[dict[str, Any]] = []
        if self.state == APPROACH:
            if distance <= self.params.close_distance:
                self._enter(DEFEND, t, "is_close", events)
        elif self.state == DEFEND:
            self._defend(t, strikes_begun, strikes_ended, events)
        elif hit_by_player:
            self._abort(t, "hit_by_player", events)
        elif attack_finished:
            self._enter(DEFEND, t, "attack_finished", events)
        elif strikes_begun and any(self.rng.random() < self.params.p_abort for _ in strikes_begun):
            self._abort(t, "player_attacking", events)
        return events

    def _defend(self, t: float, begun: list[int], ended: list[int], events: list) -> None:
        if begun or ended:  # RandomTimer waits for a time without strikes
            self._draw_timer(t)
        for label in ended:
            if self._counter is None and self.rng.random() < self.params.p_counter:
                delay = float(self.rng.exponential(self.params.reaction_time)) if self.params.reaction_time > 0 else 0.0
                self._counter = {"due": t + delay, "direction": int(label), "strike_end": t}
                events.append({"type": "counter_planned", "t": t, "direction": int(label), "delay_s": delay})
        if self._counter is not None and t >= self._counter["due"]:
            c = self._counter
            self._start_attack(t, c["direction"], "counter", events,
                               player_direction=c["direction"], reaction_s=t - c["strike_end"])
        elif t >= self._timer_due:
            self._start_attack(t, int(self.rng.integers(1, N_DIRECTIONS + 1)), "timer", events)

    def _start_attack(self, t: float, direction: int, reason: str, events: list, **extra: Any) -> None:
        self.attack = {"type": "attack", "t": t, "direction": int(direction), "reason": reason, **extra}
        events.append(dict(self.attack))
        self._enter(ATTACK, t, reason, events)

    def _abort(self, t: float, reason: str, events: list) -> None:
        events.append({"type": "abort", "t": t, "reason": reason, "direction": self.attack["direction"] if self.attack else 0})
        self._enter(DEFEND, t, reason, events)

    def _enter(self, state: str, t: float, reason: str, events: list) -> None:
        events.append({"type": "state", "t": t, "from": self.state, "to": state, "reason": reason})
        self.state, self.since = state, t
        self._counter = None
        if state == DEFEND:
            self.attack = None
            self._draw_timer(t)
        else:
            self._timer_due = math.inf

    def _draw_timer(self, t: float) -> None:
        rate = self.params.attack_rate
        self._timer_due = t + float(self.rng.exponential(1.0 / rate)) if rate > 0 else math.inf

    def to_dict(self) -> dict[str, Any]:
        """The planner's state, JSON-ready (for a HUD or a worker's events)."""
        return {
            "state": self.state,
            "since": self.since,
            "attack": dict(self.attack) if self.attack else None,
            "timer_due": None if math.isinf(self._timer_due) else self._timer_due,
            "counter": dict(self._counter) if self._counter else None,
            "params": self.params.to_dict(),
        }
