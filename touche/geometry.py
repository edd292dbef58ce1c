"""Geometry on ``scipy.spatial.transform``: poses, the head reference frame, blades, queries.

Glossary (one notation throughout):
  p   positions (..., 3) in metres;  Q  quaternions (..., 4) as (x, y, z, w), scalar last;
  pose (..., 7) = p ‖ Q (a tracked device: x y z qx qy qz qw);  T  (..., 4, 4) matrices.
World: right-handed, +Y up, the player faces -Z (OpenVR). Yaw is the rotation about +Y.
Sword (ARCHITECTURE.md): the blade runs along the right controller's -Z axis from the
controller origin (the hilt), ``DEFAULT_BLADE_M`` long; +Y of a controller points from the grip
towards the thumb.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import lfilter
from scipy.spatial.transform import Rotation

DEFAULT_BLADE_M = 1.0
_EPS = 1e-12


# --- poses ----------------------------------------------------------------------------------
def rotation(pose_or_q: np.ndarray) -> Rotation:
    """``Rotation`` of (..., 7) poses or (..., 4) quaternions (flattened to a stack)."""
    a = np.asarray(pose_or_q, dtype=np.float64)
    q = a[..., 3:7] if a.shape[-1] == 7 else a
    return Rotation.from_quat(q.reshape(-1, 4))


def make_pose(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    p, q = np.asarray(p, dtype=np.float64), np.asarray(q, dtype=np.float64)
    return np.concatenate([p, q], axis=-1)


def pose_to_matrix(pose: np.ndarray) -> np.ndarray:
    pose = np.asarray(pose, dtype=np.float64)
    lead = pose.shape[:-1]
    T = np.zeros(lead + (4, 4))
    T[..., :3, :3] = rotation(pose).as_matrix().reshape(lead + (3, 3))
    T[..., :3, 3] = pose[..., :3]
    T[..., 3, 3] = 1.0
    return T


def matrix_to_pose(T: np.ndarray) -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    lead = T.shape[:-2]
    q = Rotation.from_matrix(T[..., :3, :3].reshape(-1, 3, 3)).as_quat().reshape(lead + (4,))
    return make_pose(T[..., :3, 3], q)


def invert_pose(pose: np.ndarray) -> np.ndarray:
    pose = np.asarray(pose, dtype=np.float64)
    lead = pose.shape[:-1]
    r_inv = rotation(pose).inv()
    p = -r_inv.apply(pose[..., :3].reshape(-1, 3))
    return make_pose(p.reshape(lead + (3,)), r_inv.as_quat().reshape(lead + (4,)))


def compose_poses(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a ∘ b: ``b`` expressed in ``a``'s frame brought to the world (broadcasts)."""
    a, b = np.broadcast_arrays(np.asarray(a, np.float64), np.asarray(b, np.float64))
    lead = a.shape[:-1]
    ra, rb = rotation(a), rotation(b)
    p = a[..., :3].reshape(-1, 3) + ra.apply(b[..., :3].reshape(-1, 3))
    q = (ra * rb).as_quat()
    return make_pose(p.reshape(lead + (3,)), q.reshape(lead + (4,)))


def relative_pose(ref: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """``pose`` expressed in the frame ``ref`` (ref⁻¹ ∘ pose)."""
    return compose_poses(invert_pose(ref), pose)


def transform_points(pose: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Points given in the frame of ``pose`` brought to the world."""
    pose, p = np.asarray(pose, np.float64), np.asarray(p, np.float64)
    lead = np.broadcast_shapes(pose.shape[:-1], p.shape[:-1])
    pose = np.broadcast_to(pose, lead + (7,)).reshape(-1, 7).copy()
    p = np.broadcast_to(p, lead + (3,)).reshape(-1, 3).copy()
    out = pose[:, :3] + rotation(pose).apply(p)
    return out.reshape(lead + (3,))


def continuous_quaternions(q: np.ndarray) -> np.ndarray:
    """Flip signs along axis 0 so that consecutive quaternions have a positive dot product."""
    q = np.array(q, dtype=np.float64)
    if q.shape[0] < 2:
        return q
    dots = np.einsum("i...j,i...j->i...", q[1:], q[:-1])
    flips = np.cumprod(np.where(dots < 0, -1.0, 1.0), axis=0)
    q[1:] *= flips[..., None]
    return q


# --- yaw ------------------------------------------------------------------------------------
def yaw_of(pose_or_q: np.ndarray) -> np.ndarray:
    """Heading about +Y of a device's forward axis (-Z), 0 when looking along world -Z.

    A yaw θ rotates (0, 0, -1) to (-sin θ, 0, -cos θ): positive yaw turns towards -X (left).
    """
    a = np.asarray(pose_or_q, dtype=np.float64)
    lead = a.shape[:-1]
    fwd = rotation(a).apply([0.0, 0.0, -1.0])
    return np.arctan2(-fwd[:, 0], -fwd[:, 2]).reshape(lead)


def yaw_rotation(yaw: np.ndarray) -> Rotation:
    return Rotation.from_rotvec(np.outer(np.ravel(yaw), [0.0, 1.0, 0.0]))


# --- the head reference frame (the paper's "point of view") --------------------------------
def smoothing_alpha(time_constant_s: float, fps: float) -> float:
    """Weight of the newest sample for exponential smoothing with the given time constant."""
    if time_constant_s <= 0:
        return 1.0
    return float(1.0 - np.exp(-1.0 / (time_constant_s * fps)))


def head_reference_frames(head: np.ndarray, alpha: float) -> np.ndarray:
    """(N, 7) yaw-only frames following the head with exponential smoothing.

    y[0] = x[0]; y[n] = α·x[n] + (1-α)·y[n-1] for the position and for the unwrapped yaw.
    :class:`HeadFrameSmoother` computes the same one frame at a time.
    """
    head = np.asarray(head, dtype=np.float64)
    if head.shape[0] == 0:
        return np.zeros((0, 7))
    yaw = np.unwrap(yaw_of(head))
    x = np.column_stack([head[:, :3], yaw])
    b, a = [alpha], [1.0, -(1.0 - alpha)]
    zi = (1.0 - alpha) * x[0]
    y, _ = lfilter(b, a, x, axis=0, zi=zi[None, :])
    return make_pose(y[:, :3], yaw_rotation(y[:, 3]).as_quat())


class HeadFrameSmoother:
    """Streaming twin of :func:`head_reference_frames` (same maths, one frame at a time)."""

    def __init__(self, alpha: float) -> None:
        self.alpha = float(alpha)
        self.reset()

    def reset(self) -> None:
        self._state: np.ndarray | None = None
        self._last_raw_yaw = 0.0
        self._unwrapped = 0.0

    def update(self, head_pose: np.ndarray) -> np.ndarray:
        # Scalar maths on purpose (one frame; scipy's per-call overhead dominates here):
        # yaw_of for one quaternion and yaw_rotation's (0, sin(θ/2), 0, cos(θ/2)).
        x, y, z, qx, qy, qz, qw = (float(v) for v in head_pose[:7])
        raw = math.atan2(2.0 * (qx * qz + qw * qy), 1.0 - 2.0 * (qx * qx + qy * qy))
        if self._state is None:
            self._unwrapped = raw
            self._state = np.array([x, y, z, raw], dtype=np.float64)
        else:
            d = (raw - self._last_raw_yaw + math.pi) % (2 * math.pi) - math.pi
            self._unwrapped += d
            a = self.alpha
            self._state = a * np.array([x, y, z, self._unwrapped]) + (1.0 - a) * self._state
        self._last_raw_yaw = raw
        s = self._state
        half = 0.5 * float(s[3])
        return np.array([s[0], s[1], s[2], 0.0, math.sin(half), 0.0, math.cos(half)])


# --- blades ---------------------------------------------------------------------------------
def turn_ahead_to(D: np.ndarray) -> Rotation:
    """The smallest rotations turning ahead (-Z) onto the unit directions ``D`` (N, 3): a
    controller held with no roll pointing its blade along ``D``. Smooth for every direction
    but straight back (+Z), so a blade may pass over the top (Euler angles flip there)."""
    D = np.asarray(D, dtype=np.float64).reshape(-1, 3)
    axis = np.cross([0.0, 0.0, -1.0], D)
    s = np.linalg.norm(axis, axis=1, keepdims=True)
    angle = np.arctan2(s, -D[:, 2:3])
    return Rotation.from_rotvec(axis * np.where(s > 1e-9, angle / np.maximum(s, 1e-12), 1.0))


def blade_from_controller(pose: np.ndarray, length: float = DEFAULT_BLADE_M) -> np.ndarray:
    """(..., 2, 3) blade [tip, hilt] of a controller pose: the blade runs along its -Z axis."""
    pose = np.asarray(pose, dtype=np.float64)
    hilt = pose[..., :3]
    tip = transform_points(pose, np.array([0.0, 0.0, -float(length)]))
    return np.stack([tip, hilt], axis=-2)


def blade_direction(blade: np.ndarray) -> np.ndarray:
    """(..., 3) unit vector from hilt to tip of (..., 2, 3) [tip, hilt] blades."""
    blade = np.asarray(blade, dtype=np.float64)
    d = blade[..., 0, :] - blade[..., 1, :]
    return d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), _EPS)


# --- queries --------------------------------------------------------------------------------
def closest_points_segments(p1, q1, p2, q2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closest points between segments [p1, q1] and [p2, q2] (vectorised over leading axes).

    Returns (c1, c2, distance). Ericson, Real-Time Collision Detection, §5.1.9, with the
    degenerate (point) cases handled.
    """
    p1, q1, p2, q2 = (np.asarray(v, dtype=np.float64) for v in (p1, q1, p2, q2))
    p1, q1, p2, q2 = np.broadcast_arrays(p1, q1, p2, q2)
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a = np.einsum("...i,...i->...", d1, d1)
    e = np.einsum("...i,...i->...", d2, d2)
    f = np.einsum("...i,...i->...", d2, r)
    c = np.einsum("...i,...i->...", d1, r)
    b = np.einsum("...i,...i->...", d1, d2)
    denom = a * e - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denom > _EPS, np.clip((b * f - c * e) / np.where(denom > _EPS, denom, 1), 0, 1), 0.0)
        s = np.where(a <= _EPS, 0.0, s)
        t = np.where(e > _EPS, (b * s + f) / np.where(e > _EPS, e, 1), 0.0)
        # t outside [0, 1]: clamp and recompute s
        t_clamped = np.clip(t, 0.0, 1.0)
        s_re = np.where(a > _EPS, np.clip((t_clamped * b - c) / np.where(a > _EPS, a, 1), 0, 1), 0.0)
        s = np.where((t < 0) | (t > 1), s_re, s)
        t = t_clamped
        # first segment a point
        t = np.where(a <= _EPS, np.where(e > _EPS, np.clip(f / np.where(e > _EPS, e, 1), 0, 1), 0.0), t)
    c1 = p1 + d1 * s[..., None]
    c2 = p2 + d2 * t[..., None]
    return c1, c2, np.linalg.norm(c1 - c2, axis=-1)


def closest_points_segment_pair(p1, q1, p2, q2) -> tuple[list[float], list[float], float]:
    """:func:`closest_points_segments` of one pair of segments, on plain floats.

    The same branches as the vectorised version, without numpy's per-call overhead (a few µs
    instead of ~50): for the runtime's per-frame step. Arguments are sequences of 3 floats;
    returns (c1, c2, distance) with the points as lists.
    """
    p1x, p1y, p1z = float(p1[0]), float(p1[1]), float(p1[2])
    p2x, p2y, p2z = float(p2[0]), float(p2[1]), float(p2[2])
    d1x, d1y, d1z = float(q1[0]) - p1x, float(q1[1]) - p1y, float(q1[2]) - p1z
    d2x, d2y, d2z = float(q2[0]) - p2x, float(q2[1]) - p2y, float(q2[2]) - p2z
    rx, ry, rz = p1x - p2x, p1y - p2y, p1z - p2z
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    c = d1x * rx + d1y * ry + d1z * rz
    b = d1x * d2x + d1y * d2y + d1z * d2z
    denom = a * e - b * b
    s = min(max((b * f - c * e) / denom, 0.0), 1.0) if denom > _EPS else 0.0
    if a <= _EPS:
        s = 0.0
    t = (b * s + f) / e if e > _EPS else 0.0
    t_clamped = min(max(t, 0.0), 1.0)
    if t < 0.0 or t > 1.0:  # t outside [0, 1]: clamp and recompute s
        s = min(max((t_clamped * b - c) / a, 0.0), 1.0) if a > _EPS else 0.0
    t = t_clamped
    if a <= _EPS:  # first segment a point
        t = min(max(f / e, 0.0), 1.0) if e > _EPS else 0.0
    c1 = [p1x + d1x * s, p1y + d1y * s, p1z + d1z * s]
    c2 = [p2x + d2x * t, p2y + d2y * t, p2z + d2z * t]
    return c1, c2, math.sqrt((c1[0] - c2[0]) ** 2 + (c1[1] - c2[1]) ** 2 + (c1[2] - c2[2]) ** 2)


def yaw_pitch_towards(origin: np.ndarray, target: np.ndarray, frame: np.ndarray | None = None) -> np.ndarray:
    """(..., 2) yaw and pitch that turn a view from ``origin`` towards ``target``.

    Angles are measured in ``frame`` (a (..., 7) pose whose orientation is used; world when
    None) with the view's forward axis +Z (character space, facing the player): yaw is the
    angle about +Y from +Z towards +X, pitch the elevation above the horizontal plane.
    """
    d = np.asarray(target, dtype=np.float64) - np.asarray(origin, dtype=np.float64)
    if frame is not None:
        frame = np.broadcast_to(np.asarray(frame, dtype=np.float64), d.shape[:-1] + (7,)).copy()
        d = rotation(frame).inv().apply(d.reshape(-1, 3)).reshape(d.shape)
    yaw = np.arctan2(d[..., 0], d[..., 2])
    pitch = np.arctan2(d[..., 1], np.hypot(d[..., 0], d[..., 2]))
    return np.stack([yaw, pitch], axis=-1)
