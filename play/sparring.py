"""A sparring partner: the virtual player striking at random and parrying the character's attacks.

Built on :class:`collector.virtual_player.VirtualPlayer` (its public ``prompt`` and
``evaluate``): the sparring player *prompts itself* with a random direction (1..8, uniform)
after a wait drawn from an exponential with mean ``1 / strike_rate``, counted from the end of
its previous strike, so ``strike_rate`` is the rate while it is free to strike. It starts once
the character has arrived (the fight's Approach ends) or after ``start_s``.

With probability ``p_parry`` it raises its sword against each attack of the character: after
``parry_reaction_s`` both hands move (smoothstep, ``PARRY_FADE_S``) to a guard across the
attack's path (the blade perpendicular to the attack's direction in the view plane, its middle
in front of the face), hold it for ``parry_hold_s`` and go back. A parry overrides a strike
in progress.

It is a device like the others (``collector.devices.base``): ``open``, ``read(t)``,
``read_many(ts)``, ``close``, plus the fight's hook ``notice(event)`` (the fight passes every
event it raises) and ``annotate`` (the ground truth of a press, as the simulated device).
Frames are evaluated in chunks of ``chunk_s`` (the virtual player is vectorised over time);
a parry decided after a chunk was evaluated drops the frames it changes.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from collector.devices.base import Sample
from collector.player_moves import NO_MOVES
from collector.virtual_player import QuaternionContinuity, VirtualPlayer
from touche.data.schema import CLASS_DIRECTIONS
from touche.geometry import DEFAULT_BLADE_M, yaw_of, yaw_rotation
from touche.runtime.settings import check_number, from_dict

PARRY_FADE_S = 0.2
DESCRIPTION = "the virtual player sparring: random strikes, parries against the character's attacks"


@dataclass(frozen=True)
class SparringStyle:
    strike_rate: float = 1.0  # strikes per second while free to strike
    p_parry: float = 0.7  # probability of parrying an attack of the character
    parry_reaction_s: float = 0.25
    parry_hold_s: float = 0.9
    start_s: float = 6.0  # strike from here on even if the fight never said the character arrived

    def __post_init__(self) -> None:
        for f in fields(self):
            hi = 1.0 if f.name == "p_parry" else 1000.0
            object.__setattr__(self, f.name, check_number(f"sparring {f.name}", getattr(self, f.name), 0.0, hi))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SparringStyle:
        return from_dict(cls, d, "sparring option")

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


class SparringPlayer:
    name = "sparring"

    def __init__(self, style: SparringStyle | None = None, *, seed: int = 0, height_m: float = 1.75,
                 handedness: str = "right", blade_m: float = DEFAULT_BLADE_M, chunk_s: float = 1.0) -> None:
        self.style = style or SparringStyle()
        # no moves between strikes: the fight's figures (blocks, counters) count strikes and
        # parries, and stay comparable with the runs before the moves (collector.player_moves)
        self.player = VirtualPlayer(height_m=height_m, handedness=handedness, seed=seed, blade_m=blade_m, moves=NO_MOVES)
        self.blade_m = float(blade_m)
        self._upper = 2 if handedness == "right" else 1  # device index carrying the blade
        self._rng = np.random.default_rng([seed, 7])  # strike times and directions, parries
        self._started_at: float | None = None
        self._next_prompt: float | None = None
        self.parries: list[tuple[float, float, int]] = []  # (start, end, the attack's direction)
        self._continuity = QuaternionContinuity()
        self._chunk_n = max(1, round(chunk_s * 90))
        self._cache_t = np.zeros(0)
        self._cache = (np.zeros((0, 3, 7)), np.zeros(0, bool))
        self.is_open = False

    # --- the device protocol -------------------------------------------------------------
    def open(self) -> None:
        self.is_open = True

    def close(self) -> None:
        self.is_open = False

    def read(self, t: float) -> Sample:
        poses, tracked, button = self.read_many([t])
        return Sample(t=float(t), poses=poses[0], tracked=tracked[0], button=bool(button[0]))

    def read_many(self, ts) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Poses (N, 3, 7), tracked (N, 3), button (N,) at increasing times ``ts``."""
        ts = np.atleast_1d(np.asarray(ts, np.float64))
        i = self._cached(float(ts[0]))
        c = self._cache_t
        if i + len(ts) <= len(c) and np.allclose(c[i : i + len(ts)], ts, rtol=0, atol=1e-9):  # the usual case: one block
            sl = slice(i, i + len(ts))
            return self._cache[0][sl].copy(), np.ones((len(ts), 3), bool), self._cache[1][sl].copy()
        poses = np.empty((len(ts), 3, 7))
        button = np.empty(len(ts), bool)
        for k, t in enumerate(ts.tolist()):
            j = self._cached(t)
            poses[k], button[k] = self._cache[0][j], self._cache[1][j]
        return poses, np.ones((len(ts), 3), bool), button

    def _cached(self, t: float) -> int:
        c = self._cache_t
        if len(c) and c[0] <= t <= c[-1] + 1e-9:
            i = int(np.searchsorted(c, t - 1e-9))
            if abs(c[i] - t) < 1e-9:
                return i
        self._evaluate(t + np.arange(self._chunk_n) / 90.0)
        return 0

    def _evaluate(self, ts: np.ndarray) -> None:
        self._plan_until(float(ts[-1]))
        poses, button = self.player.evaluate(ts)
        self._apply_parries(ts, poses)
        self._continuity.fix(poses)
        self._cache_t, self._cache = ts, (poses, button)

    # --- the fight's hooks ---------------------------------------------------------------
    def notice(self, event: dict[str, Any]) -> None:
        """Every event of the fight: the character's arrival starts the strikes, its attacks
        may be parried."""
        t = float(event.get("t", 0.0))
        if event.get("type") == "state" and event.get("from") == "approach" and self._started_at is None:
            self._start(t)
        elif event.get("type") == "attack" and self._rng.random() < self.style.p_parry:
            s = self.style
            start = t + s.parry_reaction_s
            self.parries.append((start, start + s.parry_hold_s, int(event.get("direction", 1))))
            keep = self._cache_t < start  # frames already evaluated that the parry changes go
            self._cache_t, self._cache = self._cache_t[keep], (self._cache[0][keep], self._cache[1][keep])

    def annotate(self, t_start: float, t_stop: float) -> tuple[int, int] | None:
        return self.player.take_truth(t_start, t_stop)

    # --- strikes -------------------------------------------------------------------------
    def _start(self, t: float) -> None:
        self._started_at = t
        self._next_prompt = t + self._wait()

    def _wait(self) -> float:
        rate = self.style.strike_rate
        return float(self._rng.exponential(1.0 / rate)) if rate > 0 else math.inf

    def _plan_until(self, t: float) -> None:
        """Prompt the virtual player for every strike due by ``t`` (in time order)."""
        if self._started_at is None and t >= self.style.start_s:
            self._start(self.style.start_s)
        while self._next_prompt is not None and self._next_prompt <= t:
            tp = self._next_prompt
            free = max(self.player.busy_until, self._parry_end(tp))
            if tp < free:  # still striking or parrying: wait again from then
                self._next_prompt = free + self._wait()
                continue
            self.player.prompt(int(self._rng.integers(1, 9)), tp)
            self._next_prompt = self.player.busy_until + self._wait()

    def _parry_end(self, t: float) -> float:
        ends = [b + PARRY_FADE_S for a, b, _ in self.parries if a - 1.0 <= t <= b + PARRY_FADE_S]
        return max(ends, default=-math.inf)

    # --- parries -------------------------------------------------------------------------
    def _apply_parries(self, ts: np.ndarray, poses: np.ndarray) -> None:
        for start, end, direction in self.parries:
            if start > ts[-1] or end + PARRY_FADE_S < ts[0]:
                continue
            w = _parry_weight(ts, start, end)
            if not np.any(w > 0):
                continue
            m = w > 0
            target = self._parry_pose(poses[m, 0], direction)
            for j in (1, 2):
                poses[m, j, :3] += w[m, None] * (target[:, j, :3] - poses[m, j, :3])
                poses[m, j, 3:] = _slerp_rows(poses[m, j, 3:], target[:, j, 3:], w[m])

    def _parry_pose(self, head: np.ndarray, direction: int) -> np.ndarray:
        """(N, 3, 7) hands on a guard across an attack of ``direction`` (head-relative)."""
        dx, dy = CLASS_DIRECTIONS[direction]
        across = np.array([-dy, dx, 0.0])  # perpendicular to the attack's path, in the view plane
        if across[1] < 0 or (across[1] == 0 and across[0] < 0):
            across = -across  # tip up, or to the right
        d_body = across + np.array([0.0, 0.0, -0.35])  # and a little forward
        d_body /= np.linalg.norm(d_body)
        yaw = yaw_rotation(yaw_of(head))
        mid = head[:, :3] + yaw.apply(np.array([0.0, -0.12, -0.5]))
        d = yaw.apply(d_body)
        hilt = mid - 0.5 * self.blade_m * d
        rot = Rotation.from_matrix(_frames_along(d))
        out = np.empty((len(head), 3, 7))
        out[:, 0] = head
        lower = 1 if self._upper == 2 else 2
        out[:, self._upper, :3], out[:, lower, :3] = hilt, hilt - self.player.grip_m * d
        out[:, 1, 3:] = out[:, 2, 3:] = rot.as_quat()
        return out


def _parry_weight(ts: np.ndarray, start: float, end: float) -> np.ndarray:
    up = np.clip((ts - start) / PARRY_FADE_S, 0.0, 1.0)
    down = np.clip((end + PARRY_FADE_S - ts) / PARRY_FADE_S, 0.0, 1.0)
    x = np.minimum(up, down)
    return x * x * (3.0 - 2.0 * x)


def _frames_along(d: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations whose -Z axis is ``d`` (N, 3) and whose +Y leans towards world up."""
    z = -d
    up = np.where(np.abs(z[:, 1:2]) > 0.95, np.array([[0.0, 0.0, 1.0]]), np.array([[0.0, 1.0, 0.0]]))
    x = np.cross(up, z)
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


def _slerp_rows(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Per-row slerp of quaternions a -> b (N, 4) by weights w (N,) (the shortest arc)."""
    ra, rb = Rotation.from_quat(a), Rotation.from_quat(b)
    return (Rotation.from_rotvec((rb * ra.inv()).as_rotvec() * w[:, None]) * ra).as_quat()
