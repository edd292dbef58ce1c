"""``simulated``: the virtual player as a device (the default source; always available).

It answers the session's prompts (``prompt``) like a person and reports the ground truth of
each take (``annotate``). For tests it can also pretend to disconnect (``disconnect_at``) or
to lose tracking of one device for a while (``tracking_loss``).
"""

from __future__ import annotations

import numpy as np

from collector.devices.base import DeviceLost, Sample
from collector.player_moves import MoveRanges
from collector.virtual_player import PlayerStyle, QuaternionContinuity, StrikeRanges, VirtualPlayer
from touche.geometry import DEFAULT_BLADE_M

DESCRIPTION = "a virtual player that answers the prompts (no hardware)"


def get_backend() -> type[SimulatedDevice]:
    return SimulatedDevice


def unavailable_reason() -> str:
    return ""


class SimulatedDevice:
    name = "simulated"

    def __init__(
        self,
        *,
        height_m: float = 1.75,
        handedness: str = "right",
        seed: int = 0,
        blade_m: float = DEFAULT_BLADE_M,
        arm_length_m: float | None = None,
        style: PlayerStyle | None = None,
        ranges: StrikeRanges | None = None,
        moves: MoveRanges | None = None,
        disconnect_at: float | None = None,
        lost_for_s: float = 2.0,
        tracking_loss: tuple[tuple[float, float, int], ...] = (),
    ) -> None:
        self.player = VirtualPlayer(
            height_m=height_m, handedness=handedness, seed=seed, blade_m=blade_m,
            arm_length_m=arm_length_m, style=style, ranges=ranges, moves=moves,
        )
        self.disconnect_at = disconnect_at
        self.lost_for_s = float(lost_for_s)
        self.tracking_loss = tuple(tracking_loss)
        self._continuity = QuaternionContinuity()
        self.is_open = False

    def open(self) -> None:
        self.is_open = True

    def close(self) -> None:
        self.is_open = False

    def _lost(self, t: np.ndarray) -> np.ndarray:
        if self.disconnect_at is None:
            return np.zeros(t.shape, dtype=bool)
        return (t >= self.disconnect_at) & (t < self.disconnect_at + self.lost_for_s)

    def read_many(self, ts) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Poses (N, 3, 7), tracked (N, 3), button (N,) at stream times ``ts``."""
        ts = np.atleast_1d(np.asarray(ts, dtype=np.float64))
        if self._lost(ts).any():
            raise DeviceLost("simulated device disconnected")
        poses, button = self.player.evaluate(ts)
        self._continuity.fix(poses)
        tracked = np.ones((ts.shape[0], 3), dtype=bool)
        for t0, t1, j in self.tracking_loss:
            tracked[(ts >= t0) & (ts < t1), int(j)] = False
        return poses, tracked, button

    def read(self, t: float) -> Sample:
        poses, tracked, button = self.read_many([t])
        return Sample(t=float(t), poses=poses[0], tracked=tracked[0], button=bool(button[0]))

    def prompt(self, label: int, t: float) -> None:
        self.player.prompt(label, t)

    def annotate(self, t_start: float, t_stop: float) -> tuple[int, int] | None:
        return self.player.take_truth(t_start, t_stop)
