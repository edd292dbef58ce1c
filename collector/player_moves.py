"""The virtual player's moves between strikes: fast motion that is not a strike.

A person with a sword is rarely still between two cuts. They raise the blade over the head
after a downward cut, bring it back to the side after a cross cut, thrust, drop the tip, change
their guard, or let go with one hand and jab with it. Real drills hold such motion at the speed
of a wind-up (CMU subject 02's swordplay: the tip above 3 m/s on 36 % of the frames between
strikes, against 13 % for a player that only strikes). None of it is a strike: the button is up,
so every frame of a move is labelled "none", and a recogniser trained on the player learns that
fast motion alone is not a strike.

A move takes the tip target T and the hand centre P (body frame, as in
``collector.virtual_player``) from wherever they are to the move's pose, holds a moment and goes
back, on min-jerk curves; a jab takes the lower hand off the hilt instead. The moves before a
strike start when the previous strike's follow-through ends (they replace the slow return to
the guard) or at the prompt; the strike winds up when they are done.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from touche.runtime.settings import from_dict

MAX_BACK_RAD = 2.3  # the blade stays this far from ahead at most (straight back, "ahead" turns over)
MOVE_KINDS = ("raise", "return", "thrust", "drop", "guard", "jab")


def moves_from_dict(d: dict, where: str = "moves") -> MoveRanges:
    """MoveRanges from JSON (lists for the ranges); unknown keys and bad values are refused
    with a ``ValueError`` that starts with ``where``."""
    if not isinstance(d, dict):
        raise ValueError(f"{where}: must be a JSON object, not {type(d).__name__}")
    try:
        return from_dict(MoveRanges, {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()},
                         "setting", ValueError)
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None


@dataclass(frozen=True)
class MoveRanges:
    """The ranges moves are drawn from (uniform). ``rate`` is per player: the mean number of
    moves between two strikes (Poisson); ``rate=(0, 0)`` gives a player that only strikes.
    ``weights`` are the kinds' odds, in ``MOVE_KINDS`` order."""

    rate: tuple[float, float] = (0.2, 1.0)
    max_moves: int = 3
    weights: tuple[float, ...] = (3.0, 3.0, 1.5, 1.0, 1.5, 1.0)
    speed: tuple[float, float] = (1.3, 3.4)  # the tip's mean speed out (m/s); min-jerk peaks at 1.875x
    back: tuple[float, float] = (0.5, 1.0)  # the way back at this share of that speed
    hold_s: tuple[float, float] = (0.0, 0.35)
    pause_s: tuple[float, float] = (0.0, 0.25)  # between two moves, and before the strike's wind-up
    roll: float = 0.6  # wrist roll at the move's pose, |rad| below this
    recover_tempo: tuple[float, float] = (0.35, 1.0)  # per player: the return to the guard, x the strike ranges' recover_s

    def __post_init__(self) -> None:
        for name, top in RANGE_LIMITS.items():
            span = getattr(self, name)
            if (not isinstance(span, (tuple, list)) or len(span) != 2
                    or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in span)
                    or not 0.0 <= span[0] <= span[1] <= top):
                raise ValueError(f"move {name} must be two numbers with 0 <= low <= high <= {top:g}, not {span!r}")
        if not isinstance(self.max_moves, int) or isinstance(self.max_moves, bool) or not 0 <= self.max_moves <= 10:
            raise ValueError(f"move max_moves must be an integer in 0..10, not {self.max_moves!r}")
        if not isinstance(self.roll, (int, float)) or not 0.0 <= self.roll <= math.pi:
            raise ValueError(f"move roll must be a number in 0..pi, not {self.roll!r}")
        if self.speed[0] <= 0 or self.back[0] <= 0:
            raise ValueError("move speed and back must be above 0")
        w = self.weights
        if (not isinstance(w, (tuple, list)) or len(w) != len(MOVE_KINDS)
                or not all(isinstance(x, (int, float)) and math.isfinite(x) and x >= 0 for x in w) or sum(w) <= 0):
            raise ValueError(f"move weights must be {len(MOVE_KINDS)} non-negative odds ({', '.join(MOVE_KINDS)})")


# the ranges and their largest values: a move held for an hour would stall a session forever
RANGE_LIMITS = {"rate": 10.0, "speed": 20.0, "back": 2.0, "hold_s": 5.0, "pause_s": 5.0, "recover_tempo": 3.0}
NO_MOVES = MoveRanges(rate=(0.0, 0.0), recover_tempo=(1.0, 1.0))  # strikes and slow returns only, as before moves


@dataclass(frozen=True)
class Move:
    """One move; times absolute (the player's clock), poses in the body frame."""

    kind: str
    t0: float
    out_s: float
    hold_s: float
    back_s: float
    T: np.ndarray  # the tip target at the move's pose
    P: np.ndarray  # the hand centre there
    roll: float
    free: np.ndarray | None = None  # a jab: where the lower hand goes instead

    @property
    def t_end(self) -> float:
        return self.t0 + self.out_s + self.hold_s + self.back_s

    def weight(self, t: np.ndarray) -> np.ndarray:
        """0 -> 1 (out), 1 (hold), 1 -> 0 (back) at times ``t``."""
        return envelope(t, self.t0, self.out_s, self.t0 + self.out_s + self.hold_s, self.back_s)

    def apply(self, t: np.ndarray, T: np.ndarray, P: np.ndarray, roll: np.ndarray,
              free_w: np.ndarray, free_p: np.ndarray) -> None:
        m = (t >= self.t0) & (t < self.t_end)
        if not m.any():
            return
        a = self.weight(t[m])
        if self.free is not None:
            free_w[m] = np.maximum(free_w[m], a)
            free_p[m] = self.free
            return
        T[m], P[m] = swing(T[m], P[m], self.T, self.P, a)  # no straight line of the tip through the hands
        roll[m] += a * self.roll


def envelope(t: np.ndarray, out_at: float, out_s: float, back_at: float, back_s: float) -> np.ndarray:
    """0 -> 1 on a min-jerk from ``out_at`` over ``out_s``, and back to 0 from ``back_at`` over
    ``back_s`` (s): the weight of a move, a free hand or a step."""
    return np.minimum(_min_jerk((t - out_at) / out_s), 1.0 - _min_jerk((t - back_at) / back_s))


def _min_jerk(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)


def _slerp(u: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Unit vectors (N, 3) a share ``a`` (N,) of the way from ``u`` to ``v`` on their great circle
    (at most a right angle or so apart: see ``turn``)."""
    cos = np.clip(np.einsum("ij,ij->i", u, v), -1.0, 1.0)
    theta = np.arccos(cos)[:, None]
    s = np.sin(theta)
    small = s[:, 0] < 1e-6
    s[small] = 1.0
    w = (np.sin((1.0 - a[:, None]) * theta) * u + np.sin(a[:, None] * theta) * v) / s
    w[small] = u[small]
    return w


VIA = np.array([0.0, 1.0, -1.0]) / math.sqrt(2.0)  # where a blade turns between opposite directions: ahead and up


def turn(u: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Blade directions a share ``a`` of the turn from ``u`` (N, 3) to ``v`` (3,) or (N, 3):
    through their bisector, bent towards ahead-and-up as they come to be opposite (never
    through zero): from ahead to back over the top, from up to down through the front, never
    through straight back (where a controller's roll is undefined). The bend grows smoothly
    with the angle between them (from 120 degrees), so a turn whose ends move does not jump."""
    v = np.broadcast_to(v, u.shape)
    mid = u + v
    via = VIA - (u @ VIA)[:, None] * u  # ahead-and-up, square to u
    via_n = np.linalg.norm(via, axis=1)
    via[via_n < 1e-3] = np.array([1.0, 0.0, 0.0])
    via /= np.linalg.norm(via, axis=1, keepdims=True)
    over = np.clip(1.0 - np.linalg.norm(mid, axis=1), 0.0, 1.0)  # |u + v| = 2 cos(angle / 2): 1 at 120 degrees
    mid = mid + over[:, None] * via
    mid /= np.maximum(np.linalg.norm(mid, axis=1, keepdims=True), 1e-12)
    first = a < 0.5
    out = np.empty_like(u)
    out[first] = _slerp(u[first], mid[first], 2.0 * a[first])
    out[~first] = _slerp(mid[~first], v[~first], 2.0 * a[~first] - 1.0)
    return out


def swing(T0: np.ndarray, P0: np.ndarray, T1: np.ndarray, P1: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tip targets and hand centres (N, 3) a share ``a`` (N,) of the way from (``T0``, ``P0``)
    (N, 3) to (``T1``, ``P1``) ((3,) or (N, 3)): the hands travel straight, the blade turns about
    them (``turn``) and its reach changes evenly, so the tip never passes through the hands."""
    arm = T0 - P0
    length = np.linalg.norm(arm, axis=1)
    to = np.broadcast_to(T1 - P1, arm.shape)
    to_length = np.linalg.norm(to, axis=1)
    D = turn(arm / length[:, None], to / to_length[:, None], a)
    P = P0 + a[:, None] * (P1 - P0)
    return P + (length + a * (to_length - length))[:, None] * D, P


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _direction(side: float, azimuth: float, elevation: float) -> np.ndarray:
    """A blade direction: ``azimuth`` from ahead towards the upper hand's side, ``elevation`` up."""
    return np.array([side * math.sin(azimuth) * math.cos(elevation), math.sin(elevation),
                     -math.cos(azimuth) * math.cos(elevation)])


def move_pose(kind: str, rng: np.random.Generator, *, side: float, eyes: np.ndarray, guard_P: np.ndarray,
              centre: np.ndarray, height_m: float, reach: float, tip_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(tip target, hand centre, free hand or None) of a move of ``kind`` (body frame)."""
    u = rng.uniform
    free = None
    if kind == "raise":  # over the head, the blade up and back: where a downward cut starts
        P = eyes + np.array([side * u(-0.15, 0.25), u(0.0, 0.22), u(-0.05, 0.25) * -reach])
        back, tilt = u(1.45, MAX_BACK_RAD), u(-0.5, 0.5)  # from ahead, over the top (short of straight back)
        D = math.cos(back) * np.array([0.0, 0.0, -1.0]) + math.sin(back) * np.array([side * math.sin(tilt), math.cos(tilt), 0.0])
    elif kind == "return":  # the blade to one side, high or low, as after a cross cut
        across = float(rng.choice([-1.0, 1.0]))
        P = centre + np.array([side * across * u(0.15, 0.4) * reach, u(-0.15, 0.2) * height_m, u(0.0, 0.2) * -reach])
        D = _direction(side * across, u(0.9, 2.0), u(-0.5, 1.1))
    elif kind == "thrust":  # the hands pushed ahead, the blade ahead
        P = centre + np.array([side * u(-0.1, 0.1), u(-0.05, 0.12) * height_m, -u(0.35, 0.6) * reach])
        D = _direction(side, u(-0.35, 0.35), u(-0.3, 0.3))
    elif kind == "drop":  # the tip down to the floor, the hands low
        P = guard_P + np.array([side * u(-0.1, 0.2), -u(0.1, 0.3) * height_m, u(-0.1, 0.15) * -reach])
        D = _direction(side, u(-0.6, 0.6), u(-1.3, -0.6))
    elif kind == "guard":  # another guard: anywhere ahead
        P = guard_P + np.array([side * u(-0.35, 0.35), u(-0.15, 0.2) * height_m, u(-0.1, 0.2) * -reach])
        D = _direction(side, u(-1.4, 1.4), u(-0.4, 1.3))
    elif kind == "jab":  # the lower hand off the hilt, punching ahead
        P, D = guard_P.copy(), _unit(np.array([0.0, 1.0, -1.0]))
        free = eyes + np.array([-side * u(0.0, 0.3), -u(0.1, 0.3) * height_m, -u(0.45, 0.7) * reach])
    else:
        raise ValueError(f"unknown move kind {kind!r} (known: {', '.join(MOVE_KINDS)})")
    return P + tip_m * _unit(D), P, free


def plan_moves(rng: np.random.Generator, ranges: MoveRanges, rate: float, start: float, way_from: np.ndarray,
               **pose_kw) -> list[Move]:
    """The moves a player with ``rate`` makes from ``start``; ``way_from`` is the tip target it
    starts from, for the first move's duration (the later ones start from the one before)."""
    n = min(int(rng.poisson(rate)), ranges.max_moves) if rate > 0 else 0
    odds = np.asarray(ranges.weights, dtype=np.float64)
    moves, t, here = [], float(start), np.asarray(way_from, dtype=np.float64)
    for _ in range(n):
        kind = MOVE_KINDS[int(rng.choice(len(MOVE_KINDS), p=odds / odds.sum()))]
        T, P, free = move_pose(kind, rng, **pose_kw)
        speed = float(rng.uniform(*ranges.speed))
        way = 0.5 if free is not None else float(np.linalg.norm(T - here))
        out_s = float(np.clip(way / speed, 0.12, 1.2))
        back_s = float(np.clip(out_s / rng.uniform(*ranges.back), 0.15, 1.6))
        move = Move(kind=kind, t0=t, out_s=out_s, hold_s=float(rng.uniform(*ranges.hold_s)), back_s=back_s,
                    T=T, P=P, roll=float(rng.uniform(-ranges.roll, ranges.roll)), free=free)
        moves.append(move)
        t = move.t_end + float(rng.uniform(*ranges.pause_s))
    return moves
