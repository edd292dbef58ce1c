"""A virtual player: answers a session's prompts with two-handed sword strikes, like a person.

Notation (``touche.geometry``): p positions (..., 3), Q quaternions (x, y, z, w), a pose is
p ‖ Q. The player stands in its *body frame* (origin on the floor between the feet, +Y up,
facing -Z, its right is +X); the body frame drifts slowly in yaw and sways in the world.

The sword is held with both hands on the hilt, ``grip_m`` (8-20 cm) apart along the blade; the
upper hand (the right one for a right-handed player) carries the blade along its -Z axis
(ARCHITECTURE.md). Some players strike some of their strikes one-handed: the lower hand lets
go during the wind-up, swings out to its side and comes back during the recovery. A strike is
planned as a *tip target* T(t) and a *hand centre* P(t):

    guard --wind-up--> S --strike--> E --follow-through--> F --recovery--> guard

and after the follow-through a few fast moves that are no strikes (raises, returns, thrusts,
jabs: ``collector.player_moves``) may run over the recovery, with the button up. The strike
starts before the wind-up has ended (``flow``), so the blade turns into the cut without a stop,
as real blades do; the button is pressed in that turn. Wind-ups, recoveries and moves swing
the blade about the hands (``player_moves.swing``), never through them. With each strike the
body steps along the cut and lunges (head and hands together, ``body_follow``,
``body_lunge``), and comes back over the recovery.

In the strike the hands travel along the class direction d (right, up as the player sees it)
while the blade turns about them through ``sweep`` in the plane of d and ahead: from pointing
against d, through the target, on along d (``_blade_arc``), so the tip sweeps a wide curved
arc as real cuts do. The blade direction is D = normalise(T - upper hand). Everything is a
smooth function of time, evaluated on whole arrays of sample times, so generation at full
speed is vectorised and the same code runs in real time. The ranges everything is drawn from
(``StrikeRanges``) are fitted to real strikes (``docs/virtual-player.md``).

Randomness comes from one seeded generator; the same seed and the same prompts give the same
motion.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from collector.player_moves import Move, MoveRanges, envelope, plan_moves, swing
from touche.data.schema import CLASS_DIRECTIONS, HANDEDNESS, SegmentFlag
from touche.geometry import DEFAULT_BLADE_M, continuous_quaternions, turn_ahead_to


@dataclass(frozen=True)
class PlayerStyle:
    """How often and how much a player departs from the ideal strike (probabilities per take)."""

    p_wrong_direction: float = 0.03
    p_hesitation: float = 0.04
    p_fumble: float = 0.015  # a short accidental tap on the button before the strike
    p_hold_too_long: float = 0.008  # forgets to release the button for ~3 s
    reaction_s: tuple[float, float] = (0.3, 1.0)


@dataclass(frozen=True)
class StrikeRanges:
    """The ranges a strike is drawn from (uniform), fitted to real strikes.

    ``bench/bench_calibration.py`` measures the virtual player and the real clips of
    ``../shared/data`` the same way (``collector.calibration``) and prints both; the fit and its
    plots are in ``docs/virtual-player.md``. Per player: the tempo, the wind-up tempo, the
    guard, whether and how often the lower hand lets go, the bend habit and the raise the cuts
    down start from; per strike the rest. Durations
    are seconds before the tempos and the per-strike jitter scale them.
    """

    tempo: tuple[float, float] = (0.8, 1.25)  # per player: > 1 slower
    wind_tempo: tuple[float, float] = (0.7, 1.5)  # per player, on top of the tempo for wind-ups
    # per player, the guard, from the eyes: the hands' centre below (x height), ahead (x reach)
    # and out to the upper hand's side (m); the blade's elevation and azimuth (rad, towards that side)
    guard_below: tuple[float, float] = (0.29, 0.39)
    guard_ahead: tuple[float, float] = (-0.1, 0.22)
    guard_across: tuple[float, float] = (-0.05, 0.45)
    guard_pitch: tuple[float, float] = (0.58, 1.42)
    guard_azimuth: tuple[float, float] = (-0.8, 0.9)
    jitter: tuple[float, float] = (0.85, 1.15)  # per strike, times the tempo
    wind_s: tuple[float, float] = (0.22, 0.45)  # per metre of the tip's way from the guard (0.25..2.5 m)
    strike_s: tuple[float, float] = (0.78, 1.25)
    follow_s: tuple[float, float] = (0.12, 0.28)
    recover_s: tuple[float, float] = (0.55, 0.85)  # per metre of the tip's way back to the guard
    centre_below: tuple[float, float] = (0.19, 0.29)  # per player: the hands' centre in a strike below the eyes, x height ...
    centre_ahead: tuple[float, float] = (-0.19, 0.01)  # ... and ahead of them, x reach
    hand_travel: tuple[float, float] = (0.3, 0.7)  # the hands' travel along the class direction, x reach
    hand_bulge_m: tuple[float, float] = (0.38, 0.62)  # ... bowing forward mid-strike
    sweep: tuple[float, float] = (1.9, 3.7)  # the blade's turn about the hands (rad) ...
    lead: tuple[float, float] = (0.4, 0.6)  # ... this share of it before pointing ahead ...
    lead_down: tuple[float, float] = (0.35, 0.65)  # ... and this much more for a cut straight down (it starts over the top)
    lift: tuple[float, float] = (0.125, 0.825)  # ... raised by this share of the blade (square to the class direction)
    blade_lag: tuple[float, float] = (1.5, 2.0)  # ... and late: its turn follows the strike's progress ** this (> 1: the wrists snap late)
    curvature: float = 0.65  # sideways bend of the turn, |share of the blade| below this ...
    bend_habit: tuple[float, float] = (0.8, 1.0)  # ... per player: the share of strikes bent counterclockwise as it sees them (mirrored for left-handers)
    skew: tuple[float, float] = (0.6, 1.2)  # time warp of the strike (u ** skew): < 1 peaks early
    one_hand: tuple[float, float] = (0.3, 1.0)  # per player: share of strikes struck one-handed ...
    two_handed_players: float = 0.35  # ... except this share of players, who never let go
    free_hand_m: tuple[float, float] = (0.35, 0.6)  # the free hand's distance out to its side
    # per player: the one place its cuts down start from, the blade back over the lower hand's
    # shoulder (rad from straight back, and up), and how far a cut's start is pulled there
    raise_back: tuple[float, float] = (0.35, 0.75)
    raise_up: tuple[float, float] = (0.6, 1.0)
    raise_pull: tuple[float, float] = (0.4, 0.9)
    # per strike: the strike starts before the wind-up has ended, by this share of the wind-up
    # (at most all of it, and at most half the strike); the wind-up's last way rides on the cut's start, as the
    # submovements of a person's reach overlap, so the blade turns into the cut without a stop
    flow: tuple[float, float] = (0.6, 1.0)
    # per player: how far the body goes with a strike (it steps and lunges, head and hands
    # together): along the class direction as the player sees it (m) ...
    body_follow: tuple[float, float] = (0.1, 0.35)
    # ... and ahead in a cut down, back in a cut up (m, times the class direction's up part)
    body_lunge: tuple[float, float] = (0.1, 0.7)

    def __post_init__(self) -> None:
        lo, hi = self.blade_lag
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi <= 5.0):
            raise ValueError(f"blade_lag must be two numbers with 0 < low <= high <= 5, not {self.blade_lag!r}")


@dataclass
class Strike:
    """One planned strike; times are absolute (seconds on the player's clock)."""

    prompted: int
    label: int  # the direction actually struck
    t0: float  # wind-up starts
    durations: tuple[float, float, float, float]  # wind-up, strike (with hesitation), follow, recovery
    S: np.ndarray  # tip target at the start of the strike phase (body frame)
    E: np.ndarray
    PS: np.ndarray  # hand centre at S and at E
    PE: np.ndarray
    sweep: float  # the blade's turn about the hands (rad)
    lift: float  # the turn tilted up by this share of the blade
    hand_bulge: float  # the hands' forward bow mid-strike (m)
    lead: float  # the share of the turn before the blade points at the target
    skew: float  # the strike's time warp: its speed peaks early (< 1) or late (> 1)
    curvature: float  # sideways bend of the turn, share of the blade
    roll: float  # wrist roll at the hit (rad)
    hesitation: tuple[float, float] | None  # (progress where it stops, pause seconds)
    free: np.ndarray | None  # one-handed: where the lower hand goes meanwhile (body frame)
    press: float
    release: float
    tap: tuple[float, float] | None = None
    flags: int = 0
    raise_offset: np.ndarray | None = None  # a cut down: the blade's start pulled towards the player's raise (fades over the cut)
    after: tuple[Move, ...] = ()  # the moves that follow the follow-through (collector.player_moves)
    flow: float = 0.0  # the strike starts this long before the wind-up ends (s)
    body: np.ndarray | None = None  # the body's shift at the strike's end (body frame, m): out over the strike, back over the recovery
    blade_lag: float = 1.0  # the blade's turn follows the strike's progress ** this: > 1 it lags the hands and snaps late

    @property
    def t_wound(self) -> float:
        """When the wind-up ends (at S)."""
        return self.t0 + self.durations[0]

    @property
    def t_strike(self) -> float:
        """When the strike starts: ``flow`` before the wind-up ends."""
        return self.t_wound - self.flow

    @property
    def t_follow(self) -> float:
        return self.t_strike + self.durations[1]

    @property
    def t_recover(self) -> float:
        return self.t_follow + self.durations[2]

    @property
    def t_end(self) -> float:
        return self.t_recover + self.durations[3]

    @property
    def first_event(self) -> float:
        return min(self.t0, self.press, self.tap[0] if self.tap else self.press)

    @property
    def free_at(self) -> float:
        """When the player may wind up again: back in guard and done with its moves."""
        return max(self.t_end, self.after[-1].t_end if self.after else -math.inf)

    @property
    def last_event(self) -> float:
        return max(self.free_at, self.release)


def _min_jerk(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)


def _ease_out(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return 1.0 - (1.0 - x) ** 3


class _Wobble:
    """A smooth random signal: a sum of a few sinusoids (deterministic for its generator)."""

    def __init__(self, rng: np.random.Generator, dims: int, amplitude, freq_hz: tuple[float, float], n: int = 3):
        self.amp = np.broadcast_to(np.asarray(amplitude, dtype=np.float64), (dims,)) / math.sqrt(n)
        self.f = rng.uniform(*freq_hz, size=(n, dims)) * 2.0 * math.pi
        self.phase = rng.uniform(0.0, 2.0 * math.pi, size=(n, dims))

    def __call__(self, t: np.ndarray) -> np.ndarray:  # (N,) -> (N, dims)
        return (np.sin(t[:, None, None] * self.f + self.phase).sum(axis=1)) * self.amp


class VirtualPlayer:
    """A simulated person with a sword: call :meth:`prompt`, then :meth:`evaluate` at any times."""

    def __init__(
        self,
        *,
        height_m: float = 1.75,
        handedness: str = "right",
        arm_length_m: float | None = None,
        blade_m: float = DEFAULT_BLADE_M,
        seed: int = 0,
        style: PlayerStyle | None = None,
        ranges: StrikeRanges | None = None,
        moves: MoveRanges | None = None,
    ) -> None:
        if handedness not in HANDEDNESS:
            raise ValueError(f"handedness must be one of {HANDEDNESS}, not {handedness!r}")
        if not 1.0 <= height_m <= 2.4:
            raise ValueError(f"height_m {height_m} is outside 1.0..2.4 m")
        self.height_m = float(height_m)
        self.handedness = handedness
        self.arm_m = float(arm_length_m) if arm_length_m else 0.44 * self.height_m
        self.blade_m = float(blade_m)
        self.style = style or PlayerStyle()
        self.ranges = r = ranges or StrikeRanges()
        self.rng = np.random.default_rng(seed)
        rng = self.rng
        self.side = 1.0 if handedness == "right" else -1.0  # mirrors the body, not the classes
        self.grip_m = float(rng.uniform(0.08, 0.20))
        self.tempo = float(rng.uniform(*r.tempo))  # > 1: slower
        self.reach = float(rng.uniform(0.9, 1.1)) * self.arm_m / 0.77
        self.stance = np.array([rng.normal(0, 0.12), 0.0, rng.normal(0, 0.12)])
        self.yaw0 = float(rng.normal(0.0, 0.08))
        self.eye_h = 0.936 * self.height_m
        self.eyes = np.array([0.01 * self.side, self.eye_h, -0.03])  # body frame, standing upright
        self.guard_P, self.guard_T = self._guard()
        self.centre = self.eyes + np.array([0.03 * self.side, -float(rng.uniform(*r.centre_below)) * self.height_m,
                                            -float(rng.uniform(*r.centre_ahead)) * self.reach])
        # slow yaw drift, sway, breathing, hand jitter, head look-around
        self._yaw = _Wobble(rng, 1, 0.14, (0.004, 0.03))
        self._sway = _Wobble(rng, 3, (0.015, 0.0, 0.012), (0.08, 0.35))
        self.breath_hz = float(rng.uniform(0.2, 0.3))
        self._hand = _Wobble(rng, 3, 0.012, (0.3, 1.2))
        self._tip = _Wobble(rng, 3, 0.035, (0.15, 0.6))
        self._look = _Wobble(rng, 2, (0.07, 0.04), (0.05, 0.4))
        self._roll = _Wobble(rng, 2, 0.06, (0.1, 0.5))
        self.one_hand = 0.0 if rng.random() < r.two_handed_players else float(rng.uniform(*r.one_hand))
        self.wind_tempo = float(rng.uniform(*r.wind_tempo))
        # the moves between strikes and the tempo of the return to the guard: drawn from a
        # generator of their own, so that a player without moves strikes as it always did
        self.move_ranges = mr = moves or MoveRanges()
        self._move_rng = np.random.default_rng([seed, 1])
        self.move_rate = float(self._move_rng.uniform(*mr.rate))
        self.recover_tempo = float(self._move_rng.uniform(*mr.recover_tempo))
        self._bend_rng = np.random.default_rng([seed, 2])  # the bend's side: the other draws as without a habit
        self.bend_habit = float(self._bend_rng.uniform(*r.bend_habit))
        back, up = float(self._bend_rng.uniform(*r.raise_back)), float(self._bend_rng.uniform(*r.raise_up))
        az = -math.pi + back
        self.raise_dir = np.array([self.side * math.sin(az) * math.cos(up), math.sin(up), -math.cos(az) * math.cos(up)])
        self.raise_pull = float(self._bend_rng.uniform(*r.raise_pull))
        self._flow_rng = np.random.default_rng([seed, 3])  # the overlap of wind-up and strike: the other draws as without it
        self._body_rng = np.random.default_rng([seed, 4])  # the body's steps: likewise
        self._lag_rng = np.random.default_rng([seed, 5])  # the blade's lag behind the hands: likewise
        self.body_follow = float(self._body_rng.uniform(*r.body_follow))
        self.body_lunge = float(self._body_rng.uniform(*r.body_lunge))
        self.strikes: list[Strike] = []
        self._ends: list[float] = []  # last_event of each strike, for bisect

    def _guard(self) -> tuple[np.ndarray, np.ndarray]:
        """The player's guard: the hands' centre and the tip target (body frame)."""
        rng, r, s = self.rng, self.ranges, self.side
        below, ahead, across = (float(rng.uniform(*span)) for span in (r.guard_below, r.guard_ahead, r.guard_across))
        pitch, azimuth = float(rng.uniform(*r.guard_pitch)), float(rng.uniform(*r.guard_azimuth))
        P = self.eyes + np.array([s * across, -below * self.height_m, -ahead * self.reach])
        ahead_dir = np.array([s * math.sin(azimuth) * math.cos(pitch), math.sin(pitch), -math.cos(azimuth) * math.cos(pitch)])
        return P, P + ahead_dir

    # --- answering prompts -----------------------------------------------------------------
    def prompt(self, label: int, t: float) -> Strike | None:
        """The player sees ``label`` prompted at time ``t`` and plans a strike (or keeps the one
        it already planned for it). Returns the new strike, or None."""
        label = int(label)
        if label not in CLASS_DIRECTIONS:
            return None
        last = self.strikes[-1] if self.strikes else None
        if last is not None and t < last.press:
            if last.prompted == label:
                return None  # already on its way
            if t < last.first_event:  # changed its mind before moving: drop the old plan
                self.strikes.pop()
                self._ends.pop()
                last = self.strikes[-1] if self.strikes else None
        reaction = float(np.clip(self.rng.lognormal(math.log(0.55), 0.3), *self.style.reaction_s))
        t0 = t + reaction
        if last is not None:
            t0 = max(t0, last.free_at + 0.15, last.release + 0.1)
        strike = self._plan(label, t0)
        self.strikes.append(strike)
        self._ends.append(strike.last_event)
        return strike

    def _plan(self, prompted: int, t0: float) -> Strike:
        rng, st, h, s = self.rng, self.style, self.height_m, self.side
        label = prompted
        flags = 0
        if rng.random() < st.p_wrong_direction:
            label = (prompted - 1 + int(rng.choice([-1, 1]))) % 8 + 1
            flags |= SegmentFlag.WRONG_DIRECTION
        hesitation = None
        if rng.random() < st.p_hesitation:
            hesitation = (float(rng.uniform(0.25, 0.5)), float(rng.uniform(0.15, 0.35)))
            flags |= SegmentFlag.HESITATION
        arc = self._arc_of(label)
        wind, strike, follow, recover = self._durations(arc)
        if hesitation:
            strike += hesitation[1]
        flow = min(min(float(self._flow_rng.uniform(*self.ranges.flow)), 1.0) * wind, 0.5 * strike)
        t_strike = t0 + wind - flow
        t_hit_end = t_strike + strike
        press = t_strike + 0.5 * flow + float(np.clip(rng.normal(-0.03, 0.035), -0.1, 0.06))  # as the blade turns into the cut
        release = t_hit_end + float(np.clip(rng.normal(0.03, 0.04), -0.05, 0.12))
        if rng.random() < st.p_hold_too_long:
            release += float(rng.uniform(2.6, 3.4))
        tap = None
        if rng.random() < st.p_fumble:
            on = t0 - float(rng.uniform(0.15, 0.3))
            tap = (on, on + float(rng.uniform(0.03, 0.08)))
        free = None
        if rng.random() < self.one_hand:  # the lower hand lets go, out to its side
            out = float(rng.uniform(*self.ranges.free_hand_m))
            free = np.array([-s * out, 0.55 * h + rng.normal(0, 0.05), -0.15 * self.reach])
        planned = Strike(
            prompted=prompted, label=label, t0=t0, durations=(wind, strike, follow, recover), **arc,
            roll=float(rng.normal(0, 0.25)), hesitation=hesitation, free=free, press=press, release=release,
            tap=tap, flags=int(flags), flow=flow, body=self._body_shift(label),
        )
        return self._with_moves(planned)

    def _with_moves(self, k: Strike) -> Strike:
        """``k`` with the moves that follow its follow-through, instead of a plain return to the guard."""
        mrng = self._move_rng
        start = max(k.t_recover + float(mrng.uniform(0.0, 0.15)), k.release + 0.02)
        end_of_cut = k.E + (k.E - k.S) * 0.15
        after = plan_moves(mrng, self.move_ranges, self.move_rate, start, end_of_cut, side=self.side, eyes=self.eyes,
                           guard_P=self.guard_P, centre=self.centre, height_m=self.height_m, reach=self.reach,
                           tip_m=TIP_TARGET_M)
        return dataclasses.replace(k, after=tuple(after)) if after else k

    def _arc_of(self, label: int) -> dict:
        """The geometry of a strike of class ``label`` (body frame), as Strike fields."""
        rng, r = self.rng, self.ranges
        dx, dy = CLASS_DIRECTIONS[label]
        d = np.array([dx, dy, 0.0])
        Pc = self.centre + np.array([rng.normal(0, 0.03), rng.normal(0, 0.03), 0.0])
        travel = 0.5 * self.reach * float(rng.uniform(*r.hand_travel)) * d
        sweep = float(rng.uniform(*r.sweep))
        lead = float(rng.uniform(*r.lead)) + max(-dy, 0.0) * float(rng.uniform(*r.lead_down))
        arc = {"PS": Pc - travel, "PE": Pc + travel, "sweep": sweep, "lead": min(lead, 1.0 - MIN_END_RAD / sweep, MAX_BACK_RAD / sweep),
               "curvature": self._bend(float(rng.uniform(-r.curvature, r.curvature))), "hand_bulge": float(rng.uniform(*r.hand_bulge_m)),
               "skew": float(rng.uniform(*r.skew)), "lift": float(rng.uniform(*r.lift)),
               "blade_lag": float(self._lag_rng.uniform(*r.blade_lag))}
        if dy < -0.1:  # a cut down starts from the player's raise
            start = _blade_arc(d, arc, np.array([0.0]))
            D0 = start[0][0] - start[1][0]
            arc["raise_offset"] = self.raise_pull * (self.raise_dir - D0 / np.linalg.norm(D0))
        (arc["S"], arc["E"]), _ = _blade_arc(d, arc, np.array([0.0, 1.0]))
        return arc

    def _body_shift(self, label: int) -> np.ndarray | None:
        """Where a strike of ``label`` takes the body (body frame), with a per-strike jitter."""
        if self.body_follow == 0.0 and self.body_lunge == 0.0:
            return None
        dx, dy = CLASS_DIRECTIONS[label]
        k = float(self._body_rng.uniform(0.75, 1.25))
        return k * np.array([self.body_follow * dx, self.body_follow * dy, self.body_lunge * dy])

    def _bend(self, curvature: float) -> float:
        """The drawn bend on the player's habitual side (positive: counterclockwise as a
        right-hander sees it) with its habit's odds."""
        habitual = self._bend_rng.random() < self.bend_habit
        return abs(curvature) * (self.side if habitual else -self.side)

    def _durations(self, arc: dict) -> tuple[float, float, float, float]:
        """Wind-up, strike, follow-through, recovery (s): the player's tempo, a per-strike
        jitter, and for the wind-up and the recovery the tip's way to and from the guard."""
        rng, r = self.rng, self.ranges
        k = self.tempo * float(rng.uniform(*r.jitter))
        wind, strike, follow, recover = (k * float(rng.uniform(*span)) for span in (r.wind_s, r.strike_s, r.follow_s, r.recover_s))
        S, E = arc["S"], arc["E"]
        way_in = float(np.linalg.norm(S - self.guard_T))
        way_out = float(np.linalg.norm(E + 0.15 * (E - S) - self.guard_T))
        recover *= self.recover_tempo * float(np.clip(way_out, 0.5, 2.5))
        return wind * self.wind_tempo * float(np.clip(way_in, 0.25, 2.5)), strike, follow, recover

    def take_truth(self, t_start: float, t_stop: float) -> tuple[int, int] | None:
        """(label actually struck, flags) of the strike whose press lies in [t_start, t_stop)."""
        for strike in reversed(self.strikes):
            if t_start - 0.02 <= strike.press < t_stop:
                return strike.label, strike.flags
            if strike.last_event < t_start:
                break
        return None

    @property
    def busy_until(self) -> float:
        return self.strikes[-1].last_event if self.strikes else -math.inf

    # --- evaluation ------------------------------------------------------------------------
    def evaluate(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Poses (N, 3, 7) of head, left, right (world) and button (N,) at times ``t`` (N,)."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        n = t.shape[0]
        T = self.guard_T + self._tip(t)  # (N, 3) tip target, body frame
        P = self.guard_P + self._hand(t)
        breath = 0.004 * np.sin(2 * math.pi * self.breath_hz * t)
        P[:, 1] += breath
        roll = np.full(n, 0.15 * self.side) + self._roll(t)[:, 0]
        lean = np.zeros(n)
        button = np.zeros(n, dtype=bool)
        free_w, free_p = np.zeros(n), np.zeros((n, 3))  # the lower hand off the hilt: weight, place
        shift = np.zeros((n, 3))  # the body's steps with the strikes (body frame)
        lo = bisect.bisect_left(self._ends, float(t[0]))
        for strike in self.strikes[lo:]:
            if strike.first_event > t[-1]:
                break
            self._apply(strike, t, T, P, roll, lean, button)
            if strike.body is not None:
                self._step(strike, t, shift)
            if strike.free is not None:
                self._let_go(strike, t, free_w, free_p)
            for move in strike.after:
                move.apply(t, T, P, roll, free_w, free_p)
        # two hands on the hilt: the upper one carries the blade
        D = T - P
        D /= np.linalg.norm(D, axis=1, keepdims=True)
        upper = P + 0.5 * self.grip_m * D
        D = T - upper
        D /= np.linalg.norm(D, axis=1, keepdims=True)
        lower = upper - self.grip_m * D
        lower += free_w[:, None] * (free_p - lower)
        aim = turn_ahead_to(D)  # the blade turns over the top in big strikes: no Euler angles
        r_upper = aim * Rotation.from_rotvec(np.outer(roll, [0.0, 0.0, 1.0]))
        tilt = self._roll(t)[:, 1]  # the lower hand is a little misaligned on the hilt
        r_lower = aim * Rotation.from_euler("YXZ", np.column_stack([0.05 * tilt, np.full(n, 0.06), roll - 0.2 * self.side + tilt]))
        # head: eyes above the feet, leaning into the strikes, looking ahead and at the blade
        look = self._look(t)
        head_p = np.column_stack([0.01 * self.side + 0.03 * lean * np.tanh(T[:, 0] - self.guard_T[0]),
                                  self.eye_h + breath * 0.7 - 0.03 * lean, -0.03 - 0.05 * lean])
        head_yaw = look[:, 0] + 0.06 * lean * np.tanh(-(T[:, 0] - self.guard_T[0]))
        head_pitch = -0.12 + look[:, 1] + 0.08 * lean * np.tanh(T[:, 1] - self.eye_h)
        r_head = Rotation.from_euler("YXZ", np.column_stack([head_yaw, head_pitch, 0.02 * look[:, 1]]))
        # body frame -> world: slow yaw drift and sway
        yaw = self.yaw0 + self._yaw(t)[:, 0]
        r_body = Rotation.from_rotvec(np.outer(yaw, [0.0, 1.0, 0.0]))
        origin = self.stance + self._sway(t) + r_body.apply(shift)
        poses = np.empty((n, 3, 7))
        hand_r = (upper, r_upper), (lower, r_lower)
        right, left = hand_r if self.side > 0 else hand_r[::-1]
        for j, (p, r) in enumerate(((head_p, r_head), left, right)):
            poses[:, j, :3] = origin + r_body.apply(p)
            poses[:, j, 3:] = (r_body * r).as_quat()
        return poses, button

    def _apply(self, k: Strike, t, T, P, roll, lean, button) -> None:
        wind, strike, follow, recover = k.durations
        # wind-up: guard -> S
        m = (t >= k.t0) & (t < k.t_wound)
        both = m & (t >= k.t_strike)  # the strike has begun: the wind-up's way still to go rides on it
        if m.any():
            a = _min_jerk((t[m] - k.t0) / wind)
            T[m], P[m] = swing(T[m], P[m], k.S, k.PS, a)  # the blade swings about the hands, not through them
            roll[m] += a * 0.5 * k.roll
            rest_T, rest_P = T[both] - k.S, P[both] - k.PS
        # strike: S -> E along a curved arc
        m = (t >= k.t_strike) & (t < k.t_follow)
        if m.any():
            u = (t[m] - k.t_strike) / strike
            sp = self._strike_progress(u, k)
            T[m], P[m] = self._arc(k, sp)
            if both.any():
                T[both] += rest_T
                P[both] += rest_P
            roll[m] += k.roll * (0.5 * (t[m] >= k.t_wound) + 0.5 * sp)
        # follow-through beyond E, slowing down
        m = (t >= k.t_follow) & (t < k.t_recover)
        if m.any():
            a = _ease_out((t[m] - k.t_follow) / follow)[:, None]
            dT, dP = (k.E - k.S) * 0.15, (k.PE - k.PS) * 0.12
            T[m] = k.E + a * dT
            P[m] = k.PE + a * dP
            roll[m] += k.roll
        # recovery: back to the guard
        m = (t >= k.t_recover) & (t < k.t_end)
        if m.any():
            a = _min_jerk((t[m] - k.t_recover) / recover)
            F, PF = k.E + (k.E - k.S) * 0.15, k.PE + (k.PE - k.PS) * 0.12
            n = int(m.sum())
            T[m], P[m] = swing(np.broadcast_to(F, (n, 3)), np.broadcast_to(PF, (n, 3)), T[m], P[m], a)
            roll[m] += (1 - a) * k.roll
        m = (t >= k.t0) & (t < k.t_end)
        if m.any():
            x = (t[m] - k.t0) / (k.t_end - k.t0)
            lean[m] = np.sin(math.pi * x)
        button |= (t >= k.press) & (t < k.release)
        if k.tap:
            button |= (t >= k.tap[0]) & (t < k.tap[1])

    @staticmethod
    def _step(k: Strike, t: np.ndarray, shift: np.ndarray) -> None:
        """The body goes ``k.body`` with the strike's fast part (``STEP_SPAN`` of it) and comes
        back over its recovery."""
        m = (t >= k.t_strike) & (t < k.t_end)
        if m.any():
            x = t[m]
            go, span = STEP_SPAN[0] * k.durations[1], (STEP_SPAN[1] - STEP_SPAN[0]) * k.durations[1]
            a = envelope(x, k.t_strike + go, span, k.t_recover, k.durations[3])
            shift[m] += a[:, None] * k.body

    @staticmethod
    def _let_go(k: Strike, t: np.ndarray, w: np.ndarray, p: np.ndarray) -> None:
        """A one-handed strike: the lower hand leaves the hilt over the wind-up, swings out to
        ``k.free`` and comes back over the first ``FREE_HAND_BACK`` of the recovery."""
        m = (t >= k.t0) & (t < k.t_end)
        if m.any():
            x = t[m]
            back = FREE_HAND_BACK * k.durations[3]  # it is on the hilt again before the blade is back in guard
            a = envelope(x, k.t0, k.durations[0], k.t_recover, back)
            w[m] = np.maximum(w[m], a)
            p[m] = k.free

    @staticmethod
    def _strike_progress(u: np.ndarray, k: Strike) -> np.ndarray:
        """Progress 0..1 along the arc for normalised time u in [0, 1), with a pause if hesitant."""
        if k.hesitation is None:
            return _min_jerk(np.clip(u, 0.0, 1.0) ** k.skew)
        stop_at, pause = k.hesitation
        total = k.durations[1]
        t1 = (total - pause) * stop_at / total  # normalised time of reaching the pause
        t2 = t1 + pause / total
        out = np.empty_like(u)
        a, b, c = u < t1, (u >= t1) & (u < t2), u >= t2
        out[a] = stop_at * _min_jerk(u[a] / t1)
        out[b] = stop_at + 0.03 * (u[b] - t1) / (t2 - t1)
        out[c] = stop_at + 0.03 + (1 - stop_at - 0.03) * _min_jerk((u[c] - t2) / (1 - t2))
        return out

    @staticmethod
    def _arc(k: Strike, sp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        dx, dy = CLASS_DIRECTIONS[k.label]
        arc = {f: getattr(k, f) for f in ("sweep", "lead", "curvature", "hand_bulge", "lift", "PS", "PE", "raise_offset", "blade_lag")}
        return _blade_arc(np.array([dx, dy, 0.0]), arc, sp)


STEP_SPAN = (0.1, 0.75)  # the body's step with a strike: over this share of the strike's time
FREE_HAND_BACK = 0.5  # share of the recovery in which the free hand of a one-handed strike comes back
TIP_TARGET_M = 0.9  # the tip target's distance from the hands during a strike
MIN_END_RAD = 0.3  # a cut ends with its blade at least this far past ahead, along its direction ...
MAX_BACK_RAD = 2.4  # ... and starts at most this far from ahead (short of straight back, where "ahead" turns over)
HAND_WHIP = 0.5  # the hands' travel: this share on a min-jerk of the strike's progress, the rest along it


def _blade_arc(d: np.ndarray, arc: dict, sp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tip target T and hand centre P at strike progress ``sp`` (N,): the hands travel from
    ``PS`` to ``PE`` while the blade turns through ``sweep`` about them in the plane of the
    class direction ``d`` and ahead (-Z): from pointing against ``d`` (``lead`` of the turn),
    through ahead, on along ``d``, following the progress to the power ``blade_lag`` (> 1: late),
    raised by ``lift`` square to ``d`` and bent sideways by ``curvature``; the hands bow
    forward by ``hand_bulge``. A cut down starts pulled towards the player's raise
    (``raise_offset``, fading over the cut). Body frame; ``arc`` holds the Strike's fields of
    those names."""
    n = np.array([-d[1], d[0], 0.0])
    h = (1.0 - HAND_WHIP) * sp + HAND_WHIP * _min_jerk(sp)  # the hands lead in the middle, the blade whips at the ends
    bump = np.sin(math.pi * h)[:, None]
    phi = (arc["sweep"] * (np.clip(sp, 0.0, None) ** arc.get("blade_lag", 1.0) - arc["lead"]))[:, None]
    up = np.array([0.0, 1.0, 0.0]) - d[1] * d  # up, square to d: a cut across keeps its blade up, one down or up not
    D = np.cos(phi) * np.array([0.0, 0.0, -1.0]) + np.sin(phi) * d + arc["lift"] * up + arc["curvature"] * bump * n
    if arc.get("raise_offset") is not None:
        D = D + arc["raise_offset"] * (np.linalg.norm(D, axis=1) * (1.0 - sp) ** 2)[:, None]  # a unit direction's pull
    PS, PE = arc["PS"], arc["PE"]
    P = PS + h[:, None] * (PE - PS) + bump * (0.3 * arc["curvature"] * n + np.array([0.0, 0.0, -arc["hand_bulge"]]))
    return P + TIP_TARGET_M * D / np.linalg.norm(D, axis=1, keepdims=True), P


class QuaternionContinuity:
    """Keeps quaternion signs continuous across successive blocks of poses (as trackers do)."""

    def __init__(self) -> None:
        self.last: np.ndarray | None = None  # (3, 4)

    def fix(self, poses: np.ndarray) -> np.ndarray:
        """(N, 3, 7) poses, changed in place and returned."""
        q = continuous_quaternions(poses[..., 3:])
        prev = self.last if self.last is not None else np.where(q[0, :, 3:4] < 0, -q[0], q[0])
        flip = np.einsum("jk,jk->j", q[0], prev) < 0
        q[:, flip] *= -1.0
        poses[..., 3:] = q
        self.last = q[-1].copy()
        return poses
