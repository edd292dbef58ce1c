"""Strikes found from the blade's motion, labelled with its direction (``--segment auto``).

Used on streams without a button (mocap turned into a stream) and to measure any stream the
same way (``collector.strike_stats``). The blade's tip is followed in the player's view: the
yaw-only frame that follows the head with exponential smoothing, the same "point of view" as
the recogniser's features (``touche.features.gesture``): +x right, +y up, -z ahead.

A strike is a burst of tip speed:

1. the tip's speed, smoothed (``smooth_s``), peaks above ``peak_min``;
2. the strike spans the frames around the peak while the speed stays above ``edge_frac`` of
   the peak, up to a dip (a local minimum below ``dip_frac`` of the peak), at most ``max_s``;
   bursts in about the same direction less than ``merge_gap_s`` apart are one strike;
3. the tip must travel at least ``min_travel_m`` across the view (a thrust, mostly along the
   line of sight, is no directional strike);
4. of two bursts with opposite travel less than ``pair_gap_s`` apart, one clearly weaker
   (its peak speed times its travel below ``slower`` times the other's) is the wind-up or the
   recovery of the other and is dropped;
5. the class is the direction of the tip's net travel, as the player sees it
   (``touche.data.schema.CLASS_DIRECTIONS``).

Every segment is flagged ``PROPOSED`` for a curator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.signal import find_peaks

from touche.data import GestureStream, SegmentFlag
from touche.data.gestures import make_segments
from touche.data.schema import CLASS_DIRECTIONS
from touche.geometry import blade_from_controller, head_reference_frames, invert_pose, smoothing_alpha, transform_points

HEAD_TIME_CONSTANT_S = 0.5  # as the recogniser's FeatureSpec
_DIRS = np.array([CLASS_DIRECTIONS[c] for c in range(1, 9)])


@dataclass(frozen=True)
class SegmentConfig:
    smooth_s: float = 0.03  # Gaussian sigma of the tip velocity
    peak_min: float = 4.0  # m/s: a slower blade is not striking
    edge_frac: float = 0.3  # a strike spans the frames above this share of its peak speed ...
    dip_frac: float = 0.6  # ... up to a dip (local minimum) below this share of the peak
    merge_gap_s: float = 0.1  # bursts this close in about the same direction are one strike
    min_travel_m: float = 0.4  # tip travel across the view
    across_share: float = 0.5  # ... at least this share of its travel in 3D
    min_s: float = 0.1
    max_s: float = 1.0
    pair_gap_s: float = 0.8  # opposite bursts closer than this, one clearly weaker ...
    slower: float = 0.7  # ... (peak speed x travel below this share of the other's): a wind-up or recovery
    opposite_cos: float = -0.3


@dataclass(frozen=True)
class Burst:
    start: int
    stop: int  # exclusive
    peak: float  # m/s
    travel: np.ndarray  # (3,) tip travel in the view frame

    @property
    def across(self) -> np.ndarray:
        return self.travel[:2]

    @property
    def strength(self) -> float:
        return self.peak * float(np.linalg.norm(self.across))


def carrier_pose(stream: GestureStream) -> np.ndarray:
    """(N, 7) the controller carrying the blade (the upper hand: right for right-handers)."""
    return (stream.left if stream.handedness == "left" else stream.right).astype(np.float64)


def tip_in_view(stream: GestureStream) -> np.ndarray:
    """(N, 3) the blade's tip in the smoothed head yaw frame (+x right, +y up, -z ahead)."""
    blade_m = float(stream.attrs.get("blade_m", 1.0))
    tip = blade_from_controller(carrier_pose(stream), blade_m)[:, 0]
    ref = head_reference_frames(stream.head.astype(np.float64), smoothing_alpha(HEAD_TIME_CONSTANT_S, stream.fps))
    return transform_points(invert_pose(ref), tip)


def velocity(p: np.ndarray, fps: float, smooth_s: float) -> np.ndarray:
    """(N, 3) velocity of a (N, 3) path, smoothed with a Gaussian of ``smooth_s`` seconds."""
    if len(p) < 2:
        return np.zeros_like(p, dtype=np.float64)
    v = np.gradient(p, axis=0) * fps
    return gaussian_filter1d(v, smooth_s * fps, axis=0, mode="nearest") if smooth_s > 0 else v


def speed(p: np.ndarray, fps: float, smooth_s: float) -> np.ndarray:
    """(N,) smoothed speed of a (N, 3) path (:func:`velocity`)."""
    return np.linalg.norm(velocity(p, fps, smooth_s), axis=1)


def direction_class(across: np.ndarray) -> int:
    """The class (1..8) nearest to a (right, up) travel."""
    return int(np.argmax(_DIRS @ np.asarray(across, dtype=np.float64))) + 1


def _span(sp: np.ndarray, i: int, cfg: SegmentConfig, fps: float) -> tuple[int, int]:
    floor, dip = cfg.edge_frac * sp[i], cfg.dip_frac * sp[i]
    half = int(cfg.max_s * fps / 2)

    def goes_on(k: int, nxt: int) -> bool:  # from frame k on to its neighbour nxt
        return sp[nxt] >= floor and not (sp[nxt] > sp[k] and sp[k] < dip)

    a = i
    while a > max(0, i - half) and goes_on(a, a - 1):
        a -= 1
    b = i
    while b < min(len(sp) - 1, i + half) and goes_on(b, b + 1):
        b += 1
    return a, b + 1


def _merge(found: list[Burst], tip: np.ndarray, fps: float, cfg: SegmentConfig) -> list[Burst]:
    """Neighbouring bursts in about the same direction, less than ``merge_gap_s`` apart: one."""
    out: list[Burst] = []
    for k in found:
        last = out[-1] if out else None
        if last is not None and k.start - last.stop <= cfg.merge_gap_s * fps and _cos(last.across, k.across) > 0.7:
            out[-1] = Burst(last.start, k.stop, max(last.peak, k.peak), tip[k.stop - 1] - tip[last.start])
        else:
            out.append(k)
    return out


def _cos(a: np.ndarray, b: np.ndarray) -> float:
    return float(a @ b) / max(float(np.linalg.norm(a) * np.linalg.norm(b)), 1e-12)


def bursts(tip: np.ndarray, fps: float, cfg: SegmentConfig = SegmentConfig()) -> list[Burst]:
    """Steps 1-3: fast, mostly sideways tip motions, not overlapping, in time order."""
    sp = speed(tip, fps, cfg.smooth_s)
    peaks, _ = find_peaks(sp, height=cfg.peak_min)
    taken = np.zeros(len(sp), bool)
    found: list[Burst] = []
    for i in peaks[np.argsort(-sp[peaks])]:  # strongest first
        a, b = _span(sp, int(i), cfg, fps)
        if not taken[a:b].any():
            taken[a:b] = True
            found.append(Burst(a, b, float(sp[i]), tip[b - 1] - tip[a]))
    merged = _merge(sorted(found, key=lambda k: k.start), tip, fps, cfg)
    return [k for k in merged if (k.stop - k.start) >= cfg.min_s * fps and _across_enough(k, cfg)]


def _across_enough(k: Burst, cfg: SegmentConfig) -> bool:
    across = float(np.linalg.norm(k.across))
    return across >= cfg.min_travel_m and across >= cfg.across_share * float(np.linalg.norm(k.travel))


def drop_windups(found: list[Burst], fps: float, cfg: SegmentConfig = SegmentConfig()) -> list[Burst]:
    """Step 4: of neighbouring opposite bursts, one clearly stronger, keep the stronger (the strike)."""
    out = list(found)
    changed = True
    while changed:
        changed = False
        for k in range(len(out) - 1):
            a, b = out[k], out[k + 1]
            cos = _cos(a.across, b.across)
            lo, hi = sorted((a.strength, b.strength))
            if (b.start - a.stop) <= cfg.pair_gap_s * fps and cos < cfg.opposite_cos and lo < cfg.slower * hi:
                del out[k if a.strength < b.strength else k + 1]
                changed = True
                break
    return out


def find_strikes(stream: GestureStream, cfg: SegmentConfig = SegmentConfig()) -> np.ndarray:
    """Proposed segments (schema v1 rows, flagged ``PROPOSED``) of the strikes in ``stream``."""
    found = drop_windups(bursts(tip_in_view(stream), stream.fps, cfg), stream.fps, cfg)
    return make_segments([(k.start, k.stop, direction_class(k.across), 0, int(SegmentFlag.PROPOSED)) for k in found])
