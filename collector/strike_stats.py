"""How strikes move: the measures that calibrate the virtual player against real people.

Every measure is taken the same way on any gestures stream (a virtual player's, or mocap
turned into a stream by ``collector.mocap.to_stream``), on the strikes that
``collector.strike_segments`` finds, so that both sides are cut by one rule. The blade's tip
is followed in the player's view (``strike_segments.tip_in_view``); speeds are smoothed as the
segmenter smooths them.

Per strike (``MEASURES``):

| measure | meaning |
| --- | --- |
| ``duration_s`` | the segment's length |
| ``peak_speed``, ``mean_speed`` | the tip's peak and mean speed over the strike (m/s) |
| ``peak_hand_speed`` | the peak speed of the hand carrying the blade (m/s) |
| ``peak_at`` | where the peak falls, as a share of the strike (0 start, 1 end) |
| ``path_m`` | the length of the tip's path |
| ``curvature`` | how far the path bulges from its chord, per metre of chord |
| ``early_turn`` | which way the path bends: the angle (rad) from the chord to the tip's travel over the strike's first third, in the view plane, counterclockwise as the player sees it positive (mirrored for left-handers) |
| ``windup_s`` | how long the wind-up lasted: the run, just before the strike (through a turn of at most ``WINDUP_DIP_S``), in which the tip moved against the strike's direction faster than ``WINDUP_FRAC`` of the strike's peak, at most ``WINDUP_MAX_S``; NaN when there is none (the strike starts from rest) |
| ``windup_height_m`` | how far that wind-up raised the blade's tip, for strikes that go down (classes with a downward part); NaN otherwise |
| ``turn_slowest`` | how slow the blade gets as it turns from its last fast move (the wind-up, or a move before it) into the strike: the tip's lowest speed over the turn, as a share of the strike's peak. The turn runs from the last frame, at most ``TURN_LOOK_S`` before the strike, at which the tip was faster than ``TURN_FAST`` of the strike's peak, to the strike's start; NaN when there is none (the strike starts from rest) |
| ``turn_still_s`` | how long the tip is nearly still in that turn (slower than ``TURN_STILL`` of the strike's peak) |
| ``windup_peak`` | how fast that last move was: the tip's peak speed over the ``TURN_LOOK_S`` before the turn's slowest frame, as a share of the strike's peak |
| ``head_travel_m``, ``head_peak_speed`` | how far the head goes over the strike (the straight line from its first frame to its last, m) and its peak speed (m/s): people step and lunge with their cuts |
| ``fast_s`` | how long the carrying hand is faster than ``FAST_SPEED`` around its peak within the strike (the fast phase) |
| ``hand_below_m``, ``hand_ahead_m`` | where the carrying hand is during the strike, from the eyes (mean over the strike) |
| ``blade_elevation`` | the blade's mean elevation over the strike (rad, up positive) |
| ``blade_start``, ``blade_mid``, ``blade_end`` | how far the blade has turned into the cut at the strike's first, middle and last frame: its angle from ahead towards the class direction, in the plane of the two (rad; negative: still pointing against the cut, as at the end of a wind-up) |
| ``blade_turn`` | the angle between the blade's direction at the strike's first frame and at its last (rad) |

Where the hands are and how the blade points is measured in the player's view (the yaw-only
frame that follows the head, the recogniser's frame, ``touche.features.gesture``); across and
azimuth are mirrored for left-handers, so that positive is towards the carrying hand's side.

Per rest (``REST_MEASURES``): a run of at least ``REST_MIN_S`` outside every strike with the
carrying hand slower than ``REST_SPEED``: ``rest_below_m``, ``rest_ahead_m``,
``rest_across_m`` (the carrying hand from the eyes), ``rest_elevation`` and ``rest_azimuth``
(the blade's, rad; azimuth 0 is ahead). Means over the run.

Per stream: ``hands_together``, the share of frames with the two controllers less than
``TOGETHER_M`` apart; ``fast_between``, the share of the frames between the first strike and
the last, outside every strike, with the tip faster than ``BETWEEN_FAST`` (raises, returns,
thrusts: ``collector.player_moves``). :func:`speed_profiles` gives each strike's tip speed over its progress,
divided by its peak.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from collector.strike_segments import (
    HEAD_TIME_CONSTANT_S,
    SegmentConfig,
    carrier_pose,
    find_strikes,
    speed,
    tip_in_view,
    velocity,
)
from touche.data import GestureStream
from touche.data.schema import CLASS_DIRECTIONS
from touche.geometry import head_reference_frames, relative_pose, smoothing_alpha

MEASURES = ("duration_s", "peak_speed", "mean_speed", "peak_hand_speed", "peak_at", "path_m", "curvature", "early_turn",
            "windup_s", "windup_height_m", "turn_slowest", "turn_still_s", "windup_peak", "head_travel_m", "head_peak_speed", "fast_s", "hand_below_m", "hand_ahead_m", "blade_elevation",
            "blade_start", "blade_mid", "blade_end", "blade_turn")
REST_MEASURES = ("rest_below_m", "rest_ahead_m", "rest_across_m", "rest_elevation", "rest_azimuth")
STREAM_MEASURES = ("hands_together", "fast_between")
BETWEEN_FAST = 3.0  # m/s: the tip this fast between strikes is moving as fast as a wind-up
TOGETHER_M = 0.25
WINDUP_FRAC = 0.15
WINDUP_MAX_S = 1.5
WINDUP_DIP_S = 0.2  # the blade slows down while it turns from the wind-up into the strike
TURN_LOOK_S = 0.5
TURN_FAST = 0.4
TURN_STILL = 0.1
PROFILE_POINTS = 21
FAST_SPEED = 1.5  # m/s: the hand's fast phase (the founders' brief: real strikes ~0.35 s at ~4 m/s)
REST_SPEED = 0.3  # m/s
REST_MIN_S = 0.2


@dataclass
class StrikeTable:
    """Per-strike measures (arrays of one length) and per-stream measures of some streams."""

    strikes: dict[str, list[float]] = field(default_factory=lambda: {m: [] for m in MEASURES})
    rests: dict[str, list[float]] = field(default_factory=lambda: {m: [] for m in REST_MEASURES})
    streams: dict[str, list[float]] = field(default_factory=lambda: {m: [] for m in STREAM_MEASURES})
    profiles: list[np.ndarray] = field(default_factory=list)
    labels: list[int] = field(default_factory=list)

    def add(self, stream: GestureStream, segments: np.ndarray | None = None, cfg: SegmentConfig | None = None) -> None:
        """Measure ``stream`` on ``segments`` (default: the strikes the segmenter finds)."""
        cfg = cfg or SegmentConfig()
        seg = find_strikes(stream, cfg) if segments is None else segments
        tip = tip_in_view(stream)
        v = velocity(tip, stream.fps, cfg.smooth_s)
        sp = np.linalg.norm(v, axis=1)
        hand = carrier_pose(stream)[:, :3]
        hand_sp = speed(hand, stream.fps, cfg.smooth_s)
        head = stream.head[:, :3].astype(np.float64)
        head_sp = speed(head, stream.fps, cfg.smooth_s)
        place, blade = hand_in_view(stream)
        in_strike = np.zeros(len(tip), dtype=bool)
        mirror = -1.0 if stream.handedness == "left" else 1.0
        for row in seg:
            a, b = int(row["start"]), int(row["stop"])
            in_strike[a:b] = True
            if b - a < 3:
                continue
            m = _strike(tip, v, hand, hand_sp, a, b, int(row["label"]), stream.fps, mirror)
            m.update(_place(place[a:b], blade[a:b]), **_blade_turn(blade[a:b], int(row["label"]), mirror),
                     fast_s=_fast_phase(hand_sp[a:b]) / stream.fps,
                     head_travel_m=float(np.linalg.norm(head[b - 1] - head[a])), head_peak_speed=float(head_sp[a:b].max()))
            for k in MEASURES:
                self.strikes[k].append(m[k])
            self.profiles.append(np.interp(np.linspace(0, 1, PROFILE_POINTS), np.linspace(0, 1, b - a),
                                           sp[a:b] / max(float(sp[a:b].max()), 1e-9)))  # a still "strike": zeros
            self.labels.append(int(row["label"]))
        for a, b in _runs(~in_strike & (hand_sp < REST_SPEED), int(round(REST_MIN_S * stream.fps))):
            for k, x in _rest(place[a:b], blade[a:b]).items():
                self.rests[k].append(x)
        gap = np.linalg.norm(stream.left[:, :3].astype(np.float64) - stream.right[:, :3], axis=1)
        self.streams["hands_together"].append(float(np.mean(gap < TOGETHER_M)))
        between = ~in_strike
        if len(seg):
            between[:int(seg["start"].min())] = False
            between[int(seg["stop"].max()):] = False
        self.streams["fast_between"].append(float(np.mean(sp[between] > BETWEEN_FAST)) if between.any() else float("nan"))

    def values(self, measure: str) -> np.ndarray:
        group = next(g for g in (self.strikes, self.rests, self.streams) if measure in g)
        v = np.asarray(group[measure], dtype=np.float64)
        return v[np.isfinite(v)]

    @property
    def n_strikes(self) -> int:
        return len(self.labels)


def _early_turn(path: np.ndarray, mirror: float) -> float:
    chord, early = path[-1, :2] - path[0, :2], path[(len(path) - 1) // 3, :2] - path[0, :2]
    if min(np.linalg.norm(chord), np.linalg.norm(early)) < 1e-6:
        return float("nan")
    turn = math.atan2(chord[0] * early[1] - chord[1] * early[0], float(chord @ early))
    return mirror * turn


def _strike(tip, v, hand, hand_sp, a: int, b: int, label: int, fps: float, mirror: float = 1.0) -> dict[str, float]:
    sp = np.linalg.norm(v, axis=1)
    path = tip[a:b]
    chord = path[-1] - path[0]
    length = float(np.linalg.norm(chord))
    off = path - path[0]
    if length > 1e-9:
        u = chord / length
        off = off - np.outer(off @ u, u)
    across = chord[:2] / max(float(np.linalg.norm(chord[:2])), 1e-9)
    windup = _windup_start(v[:, :2] @ across, a, float(sp[a:b].max()), fps)
    goes_down = CLASS_DIRECTIONS[label][1] < -0.1 if label in CLASS_DIRECTIONS else False
    return _turn(sp, a, float(sp[a:b].max()), fps) | {
        "duration_s": (b - a) / fps,
        "peak_speed": float(sp[a:b].max()),
        "mean_speed": float(sp[a:b].mean()),
        "peak_hand_speed": float(hand_sp[a:b].max()),
        "peak_at": float(np.argmax(sp[a:b])) / max(b - a - 1, 1),
        "path_m": float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1))),
        "curvature": float(np.linalg.norm(off, axis=1).max()) / max(length, 1e-9),
        "early_turn": _early_turn(path, mirror),
        "windup_s": (a - windup) / fps if windup is not None else np.nan,
        "windup_height_m": float(tip[a, 1] - tip[windup, 1]) if windup is not None and goes_down else np.nan,
    }


def _turn(sp: np.ndarray, a: int, peak: float, fps: float) -> dict[str, float]:
    """``turn_slowest``, ``turn_still_s`` and ``windup_peak`` of the strike starting at frame
    ``a`` (the tip's speed ``sp``, the strike's peak ``peak``)."""
    lo = max(0, a - int(round(TURN_LOOK_S * fps)))
    fast = np.flatnonzero(sp[lo:a] > TURN_FAST * peak)
    if not fast.size or peak <= 0:
        return {"turn_slowest": np.nan, "turn_still_s": np.nan, "windup_peak": np.nan}
    w = lo + int(fast[-1])
    turn = sp[w:a + 1]
    slowest = w + int(np.argmin(turn))
    before = sp[max(0, slowest - int(round(TURN_LOOK_S * fps))):slowest + 1]
    return {"turn_slowest": float(sp[slowest]) / peak, "turn_still_s": float(np.sum(turn < TURN_STILL * peak)) / fps,
            "windup_peak": float(before.max()) / peak}


def hand_in_view(stream: GestureStream) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) the carrying hand and (N, 3) the blade's direction in the player's view (the
    smoothed head yaw frame: +x right, +y up, -z ahead), x mirrored for left-handers."""
    ref = head_reference_frames(stream.head.astype(np.float64), smoothing_alpha(HEAD_TIME_CONSTANT_S, stream.fps))
    rel = relative_pose(ref, carrier_pose(stream)).reshape(-1, 7)
    mirror = np.array([-1.0 if stream.handedness == "left" else 1.0, 1.0, 1.0])
    blade = Rotation.from_quat(rel[:, 3:]).apply([0.0, 0.0, -1.0]) if len(rel) else np.zeros((0, 3))
    return rel[:, :3] * mirror, blade * mirror


def _elevation(blade: np.ndarray) -> np.ndarray:
    return np.arcsin(np.clip(blade[:, 1], -1.0, 1.0))


def _place(place: np.ndarray, blade: np.ndarray) -> dict[str, float]:
    return {"hand_below_m": float(-place[:, 1].mean()), "hand_ahead_m": float(-place[:, 2].mean()),
            "blade_elevation": float(_elevation(blade).mean())}


def _blade_turn(blade: np.ndarray, label: int, mirror: float) -> dict[str, float]:
    """``blade_start``, ``blade_mid``, ``blade_end`` and ``blade_turn`` of a strike of class
    ``label`` whose blade directions (in the player's view, mirrored by ``mirror``) are ``blade``."""
    if label not in CLASS_DIRECTIONS:
        return dict.fromkeys(("blade_start", "blade_mid", "blade_end", "blade_turn"), float("nan"))
    dx, dy = CLASS_DIRECTIONS[label]
    d = np.array([mirror * dx, dy]) / math.hypot(dx, dy)
    at = {k: blade[i] for k, i in (("blade_start", 0), ("blade_mid", (len(blade) - 1) // 2), ("blade_end", len(blade) - 1))}
    out = {k: math.atan2(float(b[:2] @ d), float(-b[2])) for k, b in at.items()}
    out["blade_turn"] = math.acos(float(np.clip(blade[0] @ blade[-1], -1.0, 1.0)))
    return out


def _rest(place: np.ndarray, blade: np.ndarray) -> dict[str, float]:
    d = blade.mean(axis=0)
    return {"rest_below_m": float(-place[:, 1].mean()), "rest_ahead_m": float(-place[:, 2].mean()),
            "rest_across_m": float(place[:, 0].mean()), "rest_elevation": float(_elevation(blade).mean()),
            "rest_azimuth": float(np.arctan2(d[0], -d[2]))}


def _fast_phase(hand_sp: np.ndarray) -> int:
    """Frames of the run around the hand's peak speed in which it is faster than ``FAST_SPEED``."""
    i = int(np.argmax(hand_sp))
    if hand_sp[i] <= FAST_SPEED:
        return 0
    slow = np.flatnonzero(hand_sp <= FAST_SPEED)
    before, after = slow[slow < i], slow[slow > i]
    return int((after[0] if after.size else len(hand_sp)) - (before[-1] + 1 if before.size else 0))


def _runs(mask: np.ndarray, min_len: int) -> list[tuple[int, int]]:
    """[start, stop) of the runs of True at least ``min_len`` long."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2]) if b - a >= min_len]


def _windup_start(along: np.ndarray, a: int, peak: float, fps: float) -> int | None:
    """First frame of the wind-up of a strike starting at ``a``, from the tip's velocity along
    the strike's direction (``along``, m/s): back over the strike's own rise, through the turn
    (a short stretch of slow motion), then over the run that went the other way. None when
    the blade did not move against the strike just before it (it started from rest)."""
    lo = max(0, a - int(WINDUP_MAX_S * fps))
    thr = WINDUP_FRAC * peak
    i = a
    while i > lo and along[i - 1] > thr:  # the strike's rise
        i -= 1
    turn = i
    while i > lo and abs(along[i - 1]) <= thr:  # the turn
        i -= 1
        if turn - i > WINDUP_DIP_S * fps:
            return None
    start = i
    while start > lo and along[start - 1] < -thr:  # against the strike: the wind-up
        start -= 1
    return start if i - start >= 0.05 * fps else None


def speed_profiles(table: StrikeTable) -> np.ndarray:
    """(S, PROFILE_POINTS) tip speed over each strike's progress, divided by its peak."""
    return np.array(table.profiles).reshape(-1, PROFILE_POINTS)


def summary(values: np.ndarray) -> dict[str, float]:
    """Median and interquartile range."""
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        return {"n": 0, "median": float("nan"), "q1": float("nan"), "q3": float("nan")}
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return {"n": int(v.size), "median": float(med), "q1": float(q1), "q3": float(q3)}


def overlap(a: dict[str, float], b: dict[str, float]) -> bool:
    """Each median within the other's interquartile range."""
    return bool(b["q1"] <= a["median"] <= b["q3"] and a["q1"] <= b["median"] <= a["q3"])


MIN_JUDGED = 5  # fewer values than this on a side: an interquartile range says nothing; reported, not judged


def compare(virtual: StrikeTable, real: StrikeTable) -> dict[str, dict]:
    """Per measure: both summaries, whether they overlap, and whether both sides hold enough
    values (``MIN_JUDGED``) for the overlap to be judged."""
    out = {}
    for m in MEASURES + REST_MEASURES + STREAM_MEASURES:
        v, r = summary(virtual.values(m)), summary(real.values(m))
        out[m] = {"virtual": v, "real": r, "overlap": overlap(v, r), "judged": min(v["n"], r["n"]) >= MIN_JUDGED}
    return out
