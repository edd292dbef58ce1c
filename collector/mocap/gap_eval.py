"""Gap filling scored on real captures: cut known stretches out of complete trajectories, clean,
compare with what was recorded.

A *complete* trajectory is a marker recorded in every frame of its take. Each round cuts one gap
of ``min_gap``-``max_gap`` frames (uniform) out of a random quarter of them (so several markers
are missing at once, as in a real occlusion, and the others can donate), cleans the take with
the given options at its capture rate (no filter, no resampling: the fill itself is scored) and
scores the cut frames:

- ``covered``: the share of cut frames the cleaning filled;
- ``rmse_m``: over the filled cut frames, against the recorded positions;
- ``linear_m``: plain linear interpolation across each cut, on the same frames;
- ``ratio``: ``rmse_m / linear_m``.

Used by ``bench/bench_mocap.py --real`` and by the tests; the seed makes it repeatable.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from collector.mocap.clean import clean
from collector.mocap.clean_gaps import linear_predict
from collector.mocap.markers import Markers

SCORED = {"lowpass_hz": None, "target_rate": None}  # the fill itself, at the capture rate


@dataclass
class GapScore:
    cut_frames: int = 0
    filled_frames: int = 0
    sq: list[float] = field(default_factory=list)
    sq_linear: list[float] = field(default_factory=list)
    methods: dict[str, int] = field(default_factory=dict)

    @property
    def covered(self) -> float:
        return self.filled_frames / self.cut_frames if self.cut_frames else float("nan")

    @property
    def rmse_m(self) -> float:
        return float(np.sqrt(np.mean(self.sq))) if self.sq else float("nan")

    @property
    def linear_m(self) -> float:
        return float(np.sqrt(np.mean(self.sq_linear))) if self.sq_linear else float("nan")

    @property
    def ratio(self) -> float:
        return self.rmse_m / self.linear_m


def recorded(markers: Markers) -> Markers:
    """The take as cleaning sees it (metres, Y up, labels normalised), nothing repaired."""
    raw, _ = clean(markers, {**SCORED, "fill": [], "spikes": False, "swaps": False})
    return raw


def cut_gaps(P: np.ndarray, targets: np.ndarray, rng: np.random.Generator, min_gap: int, max_gap: int) -> list[tuple[int, int, int]]:
    """One gap (marker, start, stop) in each target, with recorded frames on both sides."""
    T = P.shape[0]
    out = []
    for m in targets.tolist():
        length = int(rng.integers(min_gap, max_gap + 1))
        if T < length + 2:
            continue
        s = int(rng.integers(1, T - length))
        out.append((m, s, s + length))
    return out


def evaluate(
    markers: Markers, rounds: int = 16, seed: int = 0, min_gap: int = 5, max_gap: int = 40,
    options: dict[str, Any] | None = None,
) -> GapScore:
    """Cut, clean and score ``rounds`` times (see the module docstring)."""
    raw = recorded(markers)
    P = raw.positions
    complete = np.flatnonzero(~np.isnan(P[..., 0]).any(axis=0))
    rng = np.random.default_rng(seed)
    score = GapScore()
    if len(complete) < 2:
        return score
    for _ in range(rounds):
        targets = rng.choice(complete, max(1, len(complete) // 4), replace=False)
        gaps = cut_gaps(P, targets, rng, min_gap, max_gap)
        Q = P.copy()
        for m, s, e in gaps:
            Q[s:e, m] = np.nan
        cut = raw.replace(positions=Q, residuals=np.where(np.isnan(Q[..., 0]), -1.0, 1.0))
        # already metres and Y up: cleaning must not scale or turn it again
        out, report = clean(cut, {**SCORED, "up_axis": "Y", "units": "m", **(options or {})})
        F = out.positions
        for m, s, e in gaps:
            ok = ~np.isnan(F[s:e, m, 0])
            score.cut_frames += e - s
            score.filled_frames += int(ok.sum())
            score.sq += np.sum((F[s:e, m] - P[s:e, m]) ** 2, axis=-1)[ok].tolist()
            score.sq_linear += np.sum((linear_predict(P, m, (s, e)) - P[s:e, m]) ** 2, axis=-1)[ok].tolist()
        for v in report["markers"].values():
            for k, n in v["filled"].items():
                score.methods[k] = score.methods.get(k, 0) + n
    return score


def complete_markers(markers: Markers) -> int:
    return int((~markers.missing.any(axis=0)).sum())
