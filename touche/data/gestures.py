"""``GestureStream``: one continuous recording of head and both hands, array-first.

A stream is the time axis ``t`` plus per-frame arrays with the frame axis first; no per-frame
Python objects. Construction validates and copies, so a stream never aliases its caller's
arrays; use ``dataclasses.replace`` (or :meth:`GestureStream.replace`) to derive a new one.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from touche.data.names import name_problem
from touche.data.schema import (
    FPS_RANGE,
    GESTURE_FPS,
    HANDEDNESS,
    HEIGHT_RANGE_M,
    N_CLASSES,
    QUAT_TOLERANCE,
    SEGMENT_DTYPE,
)


def empty_segments(n: int = 0) -> np.ndarray:
    return np.zeros(n, dtype=SEGMENT_DTYPE)


def make_segments(rows) -> np.ndarray:
    """Segment table from ``(start, stop, label[, prompted[, flags]])`` rows."""
    rows = list(rows)
    seg = empty_segments(len(rows))
    for i, row in enumerate(rows):
        start, stop, label = int(row[0]), int(row[1]), int(row[2])
        prompted = int(row[3]) if len(row) > 3 else label
        flags = int(row[4]) if len(row) > 4 else 0
        seg[i] = (start, stop, label, prompted, flags)
    return seg


def labels_from_segments(n_frames: int, segments: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame ``label`` (int8) and ``progress`` (float32) as schema v1 defines them.

    Inside a segment the label is the segment's class and progress rises linearly from 0 at
    ``start`` to 1 at ``stop - 1``; outside every segment both are 0.
    """
    return labels_in_range(segments, 0, n_frames)


def labels_in_range(segments: np.ndarray, start: int, stop: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`labels_from_segments` for the frames ``[start, stop)`` only (chunked checks)."""
    label = np.zeros(stop - start, dtype=np.int8)
    progress = np.zeros(stop - start, dtype=np.float32)
    for seg in segments[(segments["stop"] > start) & (segments["start"] < stop)]:
        a, z = int(seg["start"]), int(seg["stop"])
        length = z - a
        if length <= 0:
            continue
        i0, i1 = max(a, start), min(z, stop)
        label[i0 - start:i1 - start] = seg["label"]
        progress[i0 - start:i1 - start] = (
            (np.arange(i0, i1, dtype=np.float64) - a) / (length - 1) if length > 1 else 1.0
        )
    return label, progress


PROGRESS_EDITED_ATTR = "progress_edited"  # stream attribute: progress was hand-edited (SCHEMA.md)
_TOL = 1e-5


def progress_problem(progress: np.ndarray, segments: np.ndarray, edited: bool = False, offset: int = 0) -> str | None:
    """Why ``progress`` breaks schema v1 for ``segments``, or ``None``.

    By default progress must rise linearly over each segment (:func:`labels_from_segments`).
    A stream whose ``progress_edited`` attribute is true may hold a hand-edited curve instead:
    inside each segment non-decreasing from 0 at ``start`` to 1 at ``stop - 1``, 0 outside.
    ``progress`` may be the frames ``[offset, offset + len)`` of a longer stream (every rule
    is local, so a check in chunks overlapping by one frame sees every break).
    """
    progress = np.asarray(progress, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(progress)):
        return "progress holds NaN or infinite values"
    stop = offset + progress.shape[0]
    _, linear = labels_in_range(segments, offset, stop)
    if np.allclose(progress, linear, atol=_TOL):
        return None
    if not edited:
        return "progress does not rise linearly from 0 to 1 over each segment"
    return _edited_progress_problem(progress, segments, offset)


def _edited_progress_problem(progress: np.ndarray, segments: np.ndarray, offset: int) -> str | None:
    n = progress.shape[0]
    seg = segments[(segments["stop"] > offset) & (segments["start"] < offset + n)]
    start, stop = seg["start"].astype(np.int64) - offset, seg["stop"].astype(np.int64) - offset
    edges = np.zeros(n + 1, dtype=np.int64)
    np.add.at(edges, np.clip(start, 0, n), 1)
    np.add.at(edges, np.clip(stop, 0, n), -1)
    inside = np.cumsum(edges[:-1]) > 0
    is_start = np.zeros(n, dtype=bool)
    is_start[start[(start >= 0) & (start < n)]] = True
    if np.any(np.abs(progress[~inside]) > _TOL):
        return "progress is not 0 outside the segments"
    if np.any(progress < -_TOL) or np.any(progress > 1 + _TOL):
        return "progress leaves the range 0..1"
    rising = inside[1:] & ~is_start[1:]
    if np.any(np.diff(progress)[rising] < -_TOL):
        return "hand-edited progress decreases inside a segment"
    last = stop - 1
    last = last[(last >= 0) & (last < n)]
    if np.any(np.abs(progress[last] - 1.0) > _TOL):
        return "hand-edited progress does not reach 1 at the end of a segment"
    first = start[(stop - start > 1) & (start >= 0) & (start < n)]
    if np.any(np.abs(progress[first]) > _TOL):
        return "hand-edited progress does not start at 0"
    return None


def segments_from_button(button: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) frame ranges where ``button`` is held (stop exclusive)."""
    b = np.concatenate([[False], np.asarray(button, dtype=bool), [False]])
    edges = np.flatnonzero(np.diff(b.astype(np.int8)))
    return [(int(a), int(z)) for a, z in zip(edges[0::2], edges[1::2])]


def check_segments(segments: np.ndarray, n_frames: int) -> str | None:
    """Return a problem description if the segment table is invalid, else ``None``."""
    if segments.dtype.names is None or not set(SEGMENT_DTYPE.names) <= set(segments.dtype.names):
        return f"segments must have fields {', '.join(SEGMENT_DTYPE.names)}"
    if len(segments) == 0:
        return None
    start, stop = segments["start"].astype(np.int64), segments["stop"].astype(np.int64)
    if np.any(start < 0) or np.any(stop > n_frames) or np.any(stop <= start):
        i = int(np.flatnonzero((start < 0) | (stop > n_frames) | (stop <= start))[0])
        return f"segment {i} [{start[i]}, {stop[i]}) is empty or outside the {n_frames} frames"
    if np.any(np.diff(start) < 0) or np.any(start[1:] < stop[:-1]):
        return "segments must be sorted by start and must not overlap"
    labels = segments["label"].astype(int)
    if np.any((labels < 1) | (labels >= N_CLASSES)):
        return f"segment labels must be gesture classes 1..{N_CLASSES - 1}"
    prompted = segments["prompted"].astype(int)
    if np.any((prompted < 0) | (prompted >= N_CLASSES)):
        return f"segment prompted classes must be in 0..{N_CLASSES - 1}"
    return None


def time_problem(t: np.ndarray, what: str = "t") -> str | None:
    """Problem with a time axis (finite, strictly increasing), or ``None``."""
    if not np.all(np.isfinite(t)):
        return f"{what} holds NaN or infinite values"
    if np.any(np.diff(t) <= 0):
        return f"{what} is not strictly increasing"
    return None


def rate_problem(fps: float) -> str | None:
    lo, hi = FPS_RANGE
    if not (np.isfinite(fps) and lo <= fps <= hi):
        return f"fps {fps!r} is outside {lo:g}..{hi:g} Hz"
    return None


def height_problem(height_m: float) -> str | None:
    lo, hi = HEIGHT_RANGE_M
    if not (np.isfinite(height_m) and lo <= height_m <= hi):
        return f"height_m {height_m!r} is outside {lo:g}..{hi:g} m"
    return None


def quat_problem(q: np.ndarray, what: str) -> str | None:
    """Problem with an (..., 4) quaternion array, or ``None``."""
    if not np.all(np.isfinite(q)):
        return f"{what} holds NaN or infinite values"
    norm = np.linalg.norm(q.astype(np.float64), axis=-1)
    bad = np.abs(norm - 1.0) > QUAT_TOLERANCE
    if np.any(bad):
        i = int(np.flatnonzero(bad.reshape(-1))[0])
        return f"{what} holds non-unit quaternions (first at row {i}: norm {norm.reshape(-1)[i]:.4f})"
    return None


@dataclass(frozen=True, eq=False)
class GestureStream:
    """A continuous gestures stream (schema v1, ``/streams/<name>``).

    Poses are (N, 7) float32 as x y z qx qy qz qw in world space (metres, +Y up, player facing
    -Z). ``tracked`` is (N, 3) for head, left, right. ``label``/``progress`` follow
    ``segments`` exactly (see :func:`labels_from_segments`).
    """

    name: str
    t: np.ndarray
    head: np.ndarray
    left: np.ndarray
    right: np.ndarray
    tracked: np.ndarray
    button: np.ndarray
    label: np.ndarray
    progress: np.ndarray
    segments: np.ndarray = field(default_factory=empty_segments)
    fps: float = GESTURE_FPS
    subject: str = ""
    source: str = ""
    started: str = ""
    height_m: float = 1.75
    handedness: str = "right"
    augmented_from: str | None = None
    augment: dict[str, Any] | None = None
    frame_flags: np.ndarray | None = None
    attrs: dict[str, Any] = field(default_factory=dict)  # further attributes, JSON-able

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "name", str(self.name))
        set_(self, "t", np.array(self.t, dtype=np.float64).reshape(-1))
        n = self.t.shape[0]
        for key in ("head", "left", "right"):
            arr = np.array(getattr(self, key), dtype=np.float32)
            if arr.shape != (n, 7):
                raise ValueError(f"stream {self.name!r}: {key} has shape {arr.shape}, expected ({n}, 7)")
            set_(self, key, arr)
        tracked = np.array(self.tracked, dtype=bool)
        if tracked.shape != (n, 3):
            raise ValueError(f"stream {self.name!r}: tracked has shape {tracked.shape}, expected ({n}, 3)")
        set_(self, "tracked", tracked)
        for key, dtype in (("button", bool), ("label", np.int8), ("progress", np.float32)):
            arr = np.array(getattr(self, key), dtype=dtype).reshape(-1)
            if arr.shape != (n,):
                raise ValueError(f"stream {self.name!r}: {key} has {arr.shape[0]} frames, expected {n}")
            set_(self, key, arr)
        seg = np.array(self.segments)
        if seg.dtype != SEGMENT_DTYPE:
            seg = make_segments(seg.tolist()) if seg.dtype.names is None else seg.astype(SEGMENT_DTYPE)
        set_(self, "segments", seg.reshape(-1))
        if self.frame_flags is not None:
            ff = np.array(self.frame_flags, dtype=np.uint8).reshape(-1)
            if ff.shape != (n,):
                raise ValueError(f"stream {self.name!r}: frame_flags has {ff.shape[0]} frames, expected {n}")
            set_(self, "frame_flags", ff)
        if self.handedness not in HANDEDNESS:
            raise ValueError(f"stream {self.name!r}: handedness must be one of {HANDEDNESS}")
        set_(self, "fps", float(self.fps))
        set_(self, "height_m", float(self.height_m))
        set_(self, "attrs", dict(self.attrs))
        if self.augment is not None:
            set_(self, "augment", dict(self.augment))

    # --- construction helpers -------------------------------------------------------------
    @classmethod
    def from_segments(cls, name: str, t, head, left, right, segments, **kw) -> GestureStream:
        """A stream whose ``label``, ``progress`` (and ``button`` unless given) follow ``segments``."""
        n = len(np.asarray(t))
        seg = segments if isinstance(segments, np.ndarray) and segments.dtype == SEGMENT_DTYPE else make_segments(segments)
        label, progress = labels_from_segments(n, seg)
        kw.setdefault("button", label > 0)
        kw.setdefault("tracked", np.ones((n, 3), dtype=bool))
        return cls(name=name, t=t, head=head, left=left, right=right, label=label,
                   progress=progress, segments=seg, **kw)

    def replace(self, **changes: Any) -> GestureStream:
        return dataclasses.replace(self, **changes)

    def with_segments(self, segments: np.ndarray) -> GestureStream:
        """A copy with new segments and ``label``/``progress`` re-derived from them."""
        label, progress = labels_from_segments(self.n_frames, segments)
        return self.replace(segments=segments, label=label, progress=progress)

    # --- views -----------------------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        return int(self.t.shape[0])

    @property
    def duration(self) -> float:
        return float(self.n_frames / self.fps) if self.n_frames else 0.0

    @property
    def poses(self) -> np.ndarray:
        """(N, 3, 7) head, left, right."""
        return np.stack([self.head, self.left, self.right], axis=1)

    def class_counts(self) -> np.ndarray:
        """Number of segments of each class (9,)."""
        return np.bincount(self.segments["label"].astype(int), minlength=N_CLASSES)[:N_CLASSES]

    def problems(self) -> list[str]:
        """What breaks schema v1 in this stream (empty when valid)."""
        out = [f"name {p}" for p in [name_problem(self.name)] if p]
        out += [p for p in (time_problem(self.t), rate_problem(self.fps), height_problem(self.height_m)) if p]
        for key in ("head", "left", "right"):
            arr = getattr(self, key)
            if not np.all(np.isfinite(arr[:, :3])):
                out.append(f"{key} positions hold NaN or infinite values")
            q = quat_problem(arr[:, 3:], f"{key} rotations")
            if q:
                out.append(q)
        seg = check_segments(self.segments, self.n_frames)
        if seg:
            out.append(seg)
        else:
            label, _ = labels_from_segments(self.n_frames, self.segments)
            if not np.array_equal(label, self.label):
                out.append("label does not follow the segment table")
            problem = progress_problem(self.progress, self.segments, bool(self.attrs.get(PROGRESS_EDITED_ATTR)))
            if problem:
                out.append(problem)
        return out
