"""Gesture features: both hands in the smoothed head frame (the paper's "point of view").

The one definition that training, evaluation and the runtime share. Per frame, 14 floats:

    left  x y z qx qy qz qw | right x y z qx qy qz qw

each hand's pose expressed in a yaw-only reference frame that follows the head with
exponential smoothing (:func:`touche.geometry.head_reference_frames`), quaternions (x, y, z, w)
with their sign kept continuous along the stream (the first frame takes w >= 0).

:func:`stream_features` computes a whole stream at once; :class:`GestureFeatureStream` computes
the same numbers one frame at a time (the streaming twin, tested equal).

With ``FeatureSpec.rates`` each of the 14 is followed, after them all, by its change per
second (``RATE_NAMES``: this frame's value less the previous frame's, times the fps; 0 on a
stream's first frame): 28 floats. The paper's network reads the 14; the rates show the
instant a still blade starts to move, which its first, dilated layer sees only four frames
at a time (docs/notes/issue-15-strikes.md, part 6).

Normalisation (:class:`FeatureNormalizer`) is fitted on the training streams and stored with the
model, so the runtime applies exactly what training saw.

Targets (:func:`frame_targets`): per-frame class (``IGNORE`` inside segments flagged BAD, REDO or
INCOMPLETE: those frames are neither a gesture nor "none") and progress.

Mirror (left <-> right, :func:`mirror_stream`, :func:`mirror_features`): a recording reflected
through the player's vertical middle plane is a strike of the mirrored class (``right`` <->
``left``, ``up_right`` <-> ``up_left``, ...) by a player of the other handedness. The head's
yaw frame reflects with it, so the features of a mirrored recording are the mirrored features
(the hands swapped, x negated, each rotation's axis reflected); the trainer mirrors windows
this way (``trainers/gesture/data.py``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from touche import ToucheError
from touche.data import CLASSES, GestureStream, SegmentFlag
from touche.data.schema import CLASS_DIRECTIONS
from touche.geometry import (
    HeadFrameSmoother,
    continuous_quaternions,
    head_reference_frames,
    relative_pose,
    smoothing_alpha,
)

FEATURE_NAMES = tuple(f"{hand}.{c}" for hand in ("left", "right") for c in ("x", "y", "z", "qx", "qy", "qz", "qw"))
N_FEATURES = len(FEATURE_NAMES)  # the poses; a spec with rates has twice as many (FeatureSpec.n_features)
RATE_NAMES = tuple(f"d.{n}" for n in FEATURE_NAMES)  # each pose feature's change per second
IGNORE = -1  # target class of frames the losses and metrics skip
DEFAULT_SKIP_FLAGS = int(SegmentFlag.BAD | SegmentFlag.REDO | SegmentFlag.INCOMPLETE)


def _mirrored_classes() -> np.ndarray:
    out = np.arange(len(CLASSES))  # "none" stays "none"
    for c, (dx, dy) in CLASS_DIRECTIONS.items():
        out[c] = next(k for k, d in CLASS_DIRECTIONS.items() if np.allclose(d, (-dx, dy)))
    return out


MIRRORED_CLASS = _mirrored_classes()  # class index -> the class of the mirrored strike
# a pose (x y z qx qy qz qw) reflected through x = 0: x negated; a rotation's axis reflected
# with it and, a reflection reversing the sense of turning, negated: (qx, -qy, -qz, qw)
_POSE_MIRROR = np.array([-1.0, 1.0, 1.0, 1.0, -1.0, -1.0, 1.0])


@dataclass(frozen=True)
class FeatureSpec:
    """How features are computed; stored in every model bundle."""

    fps: float = 90.0
    head_time_constant_s: float = 0.5  # exponential smoothing of the head reference frame
    rates: bool = False  # also each feature's change per second (RATE_NAMES); the paper's: False

    @property
    def alpha(self) -> float:
        return smoothing_alpha(self.head_time_constant_s, self.fps)

    @property
    def names(self) -> tuple[str, ...]:
        return FEATURE_NAMES + (RATE_NAMES if self.rates else ())

    @property
    def n_features(self) -> int:
        return len(self.names)

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "names": list(self.names)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FeatureSpec:
        rates = d.get("rates", False)  # bundles written before rates existed have none
        if not isinstance(rates, bool):
            raise ToucheError(f"model features' rates must be true or false, not {rates!r}")
        spec = cls(fps=float(d["fps"]), head_time_constant_s=float(d["head_time_constant_s"]), rates=rates)
        names = d.get("names")
        if names is not None and tuple(names) != spec.names:
            first = next((i for i, (a, b) in enumerate(zip(names, spec.names)) if a != b), min(len(names), spec.n_features))
            given, want = (n[first] if first < len(n) else "nothing" for n in (names, spec.names))
            raise ToucheError(f"model features ({len(names)} names) differ from this version's {spec.n_features} "
                              f"({'with' if rates else 'without'} rates): name {first} is {given!r}, not {want!r}")
        return spec


def _canonical_start(q: np.ndarray) -> np.ndarray:
    """Continuous signs along axis 0, the first quaternion with w >= 0."""
    q = np.array(q, dtype=np.float64)
    if len(q) and q[0, 3] < 0:
        q[0] = -q[0]
    return continuous_quaternions(q)


def hand_features(head: np.ndarray, left: np.ndarray, right: np.ndarray, spec: FeatureSpec) -> np.ndarray:
    """(N, 14) float64 features of (N, 7) head, left and right poses."""
    head = np.asarray(head, dtype=np.float64)
    ref = head_reference_frames(head, spec.alpha)
    parts = []
    for hand in (left, right):
        rel = relative_pose(ref, np.asarray(hand, dtype=np.float64)).reshape(-1, 7)
        parts += [rel[:, :3], _canonical_start(rel[:, 3:])]
    return np.concatenate(parts, axis=1) if len(head) else np.zeros((0, N_FEATURES))


def with_rates(x: np.ndarray, fps: float) -> np.ndarray:
    """(N, F) features followed by their change per second (N, 2F): 0 on the first frame."""
    rate = np.zeros_like(x)
    rate[1:] = np.diff(x, axis=0) * fps
    return np.concatenate([x, rate], axis=1)


def stream_features(stream: GestureStream, spec: FeatureSpec) -> np.ndarray:
    """(N, spec.n_features) float32 features of a stream (its own fps must match the spec's)."""
    if abs(stream.fps - spec.fps) > 1e-6:
        raise ToucheError(f"stream {stream.name!r} is sampled at {stream.fps:g} fps; the features expect {spec.fps:g} fps")
    x = hand_features(stream.head, stream.left, stream.right, spec)
    return (with_rates(x, spec.fps) if spec.rates else x).astype(np.float32)


class GestureFeatureStream:
    """Streaming twin of :func:`stream_features`: one frame in, ``spec.n_features`` features out."""

    def __init__(self, spec: FeatureSpec) -> None:
        self.spec = spec
        self._smoother = HeadFrameSmoother(spec.alpha)
        self.reset()

    def reset(self) -> None:
        self._smoother.reset()
        self._last_q: list[tuple[float, ...] | None] = [None, None]
        self._last: list[tuple[float, ...] | None] = [None, None]  # each hand's last pose features (for the rates)

    def update(self, head: np.ndarray, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        ref = self._smoother.update(head)
        # The reference frame is a yaw about +Y (0, s, 0, c) at position r: the hand in it is
        # R_y(-θ)(p - r) and conj(q_ref) * q, written out in scalars because this runs once a
        # frame (the batch path, :func:`hand_features`, uses scipy; the tests hold them equal).
        rx, ry, rz, s, c = float(ref[0]), float(ref[1]), float(ref[2]), float(ref[4]), float(ref[6])
        cos_t, sin_t = c * c - s * s, 2.0 * s * c
        out = np.empty(self.spec.n_features)  # the poses, then (with rates) their rates, written in place
        for i, hand in enumerate((left, right)):
            px, py, pz, bx, by, bz, bw = (float(v) for v in hand[:7])
            dx, dz = px - rx, pz - rz
            q = (c * bx - s * bz, c * by - s * bw, c * bz + s * bx, c * bw + s * by)
            last = self._last_q[i]
            if (last is None and q[3] < 0) or (
                last is not None and q[0] * last[0] + q[1] * last[1] + q[2] * last[2] + q[3] * last[3] < 0
            ):
                q = (-q[0], -q[1], -q[2], -q[3])
            self._last_q[i] = q
            pose = (cos_t * dx - sin_t * dz, py - ry, sin_t * dx + cos_t * dz, *q)
            out[7 * i : 7 * i + 7] = pose
            if self.spec.rates:  # after the 14: this pose's change since the last frame, per second (0 on the first)
                before, fps = self._last[i] or pose, self.spec.fps
                out[N_FEATURES + 7 * i : N_FEATURES + 7 * i + 7] = [(a - b) * fps for a, b in zip(pose, before)]
                self._last[i] = pose
        return out


def mirror_features(x: np.ndarray) -> np.ndarray:
    """(..., 14) or (..., 28) features of the mirrored recording: the hands swapped, each pose
    reflected; a rate mirrors as its feature does (the mirror is linear)."""
    x = np.asarray(x)
    blocks = x.reshape(*x.shape[:-1], x.shape[-1] // N_FEATURES, 2, 7)  # (..., poses or poses and rates, hand, 7)
    out = blocks[..., ::-1, :] * _POSE_MIRROR
    return out.reshape(x.shape).astype(x.dtype, copy=False)


def mirror_stream(stream: GestureStream) -> GestureStream:
    """The recording reflected through the world's x = 0 plane: every pose reflected, the
    hands swapped, the handedness and every class mirrored (progress unchanged)."""
    m = _POSE_MIRROR.astype(np.float32)
    seg = stream.segments.copy()
    for key in ("label", "prompted"):
        seg[key] = MIRRORED_CLASS[seg[key].astype(np.int64)]
    other = {"left": "right", "right": "left"}
    return stream.replace(
        head=stream.head * m, left=stream.right * m, right=stream.left * m, tracked=stream.tracked[:, [0, 2, 1]],
        label=MIRRORED_CLASS[stream.label.astype(np.int64)], segments=seg,
        handedness=other.get(stream.handedness, stream.handedness),
    )


@dataclass(frozen=True)
class FeatureNormalizer:
    """Per-feature ``(x - mean) / std``, fitted on training frames and stored with the model."""

    mean: np.ndarray
    std: np.ndarray

    @classmethod
    def fit(cls, features: list[np.ndarray], min_std: float = 1e-3) -> FeatureNormalizer:
        x = np.concatenate([np.asarray(f, dtype=np.float64) for f in features], axis=0)
        if len(x) == 0:
            raise ToucheError("cannot fit feature normalisation on no frames")
        return cls(mean=x.mean(axis=0), std=np.maximum(x.std(axis=0), min_std))

    def apply(self, x: np.ndarray) -> np.ndarray:
        return (np.asarray(x) - self.mean) / self.std

    def to_dict(self) -> dict[str, list[float]]:
        return {"mean": [float(v) for v in self.mean], "std": [float(v) for v in self.std]}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FeatureNormalizer:
        mean, std = np.asarray(d["mean"], dtype=np.float64), np.asarray(d["std"], dtype=np.float64)
        if mean.shape not in ((N_FEATURES,), (2 * N_FEATURES,)) or std.shape != mean.shape or np.any(std <= 0):
            raise ToucheError(f"feature normalisation must hold {N_FEATURES} (or, with rates, {2 * N_FEATURES}) means and as many positive stds")
        return cls(mean=mean, std=std)


def frame_targets(stream: GestureStream, skip_flags: int = DEFAULT_SKIP_FLAGS) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame class (int64, ``IGNORE`` inside skipped segments) and progress (float32)."""
    y = stream.label.astype(np.int64).copy()
    for seg in stream.segments:
        if int(seg["flags"]) & skip_flags:
            y[int(seg["start"]) : int(seg["stop"])] = IGNORE
    return y, stream.progress.astype(np.float32)


def kept_segments(stream: GestureStream, skip_flags: int = DEFAULT_SKIP_FLAGS) -> np.ndarray:
    """The segments not flagged with any of ``skip_flags``."""
    seg = stream.segments
    return seg[(seg["flags"].astype(np.int64) & skip_flags) == 0]
