"""Vectorised kinematics for the procedural fighter: frames from vectors, two-bone IK, easing.

Glossary: ``p`` positions (T, 3) in metres, ``R`` ``scipy.spatial.transform.Rotation`` stacks of
length T, vectors are (T, 3). Every function works on whole clips at once (frame axis first).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

_EPS = 1e-9


def rep(v, n: int) -> np.ndarray:
    """(n, ...) writable copies of ``v`` (scipy's Rotation.apply refuses read-only views)."""
    v = np.asarray(v, dtype=np.float64)
    return np.tile(v, (n,) + (1,) * v.ndim)


def unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), _EPS)


def perpendicular(v: np.ndarray, axis: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Unit component of ``v`` perpendicular to unit ``axis``; ``fallback`` where degenerate."""
    v = np.asarray(v, dtype=np.float64)
    p = v - np.sum(v * axis, axis=-1, keepdims=True) * axis
    n = np.linalg.norm(p, axis=-1, keepdims=True)
    fb = np.broadcast_to(np.asarray(fallback, dtype=np.float64), p.shape)
    fb = fb - np.sum(fb * axis, axis=-1, keepdims=True) * axis
    p = np.where(n > 1e-4, p, fb)
    return unit(p)


def frame_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(T, 3, 3) orthonormal columns [a, b', a x b'] with b' the part of b perpendicular to a."""
    a = unit(a)
    b = perpendicular(b, a, np.array([0.0, 0.0, 1.0]))
    c = np.cross(a, b)
    return np.stack([a, b, c], axis=-1)


def rotation_mapping(a_rest: np.ndarray, b_rest: np.ndarray, a: np.ndarray, b: np.ndarray) -> Rotation:
    """Rotations taking the rest pair (a_rest, b_rest) to (a, b): a_rest -> a exactly."""
    rest = frame_matrix(np.broadcast_to(a_rest, np.shape(a)), np.broadcast_to(b_rest, np.shape(a)))
    now = frame_matrix(a, b)
    return Rotation.from_matrix(now @ np.swapaxes(rest, -1, -2))


def partial_rotation(v_from: np.ndarray, v_to: np.ndarray, fraction: float | np.ndarray) -> Rotation:
    """The shortest rotation turning ``v_from`` towards ``v_to``, scaled by ``fraction``."""
    a, b = unit(v_from), unit(v_to)
    axis = np.cross(a, b)
    s = np.linalg.norm(axis, axis=-1)
    c = np.sum(a * b, axis=-1)
    angle = np.arctan2(s, c) * fraction
    axis = np.where(s[..., None] > 1e-9, axis / np.maximum(s[..., None], 1e-12), 0.0)
    return Rotation.from_rotvec(axis * angle[..., None])


def two_bone_ik(
    start: np.ndarray, target: np.ndarray, l1: float, l2: float, pole: np.ndarray, reach: float = 0.999
) -> tuple[np.ndarray, np.ndarray]:
    """Middle joint and end positions of a two-bone chain from ``start`` towards ``target``.

    The chain bends towards ``pole`` (a direction). Targets beyond ``reach`` of full extension
    (or closer than the bones allow) are clamped along the start->target line, so the bone
    lengths hold exactly; the end then misses the target.
    """
    d_vec = np.asarray(target, dtype=np.float64) - start
    dist = np.linalg.norm(d_vec, axis=-1)
    n = unit(d_vec)
    d = np.clip(dist, abs(l1 - l2) + 1e-3, (l1 + l2) * reach)
    cos_a = np.clip((l1 * l1 + d * d - l2 * l2) / (2 * l1 * d), -1.0, 1.0)
    sin_a = np.sqrt(1.0 - cos_a * cos_a)
    b = perpendicular(pole, n, np.array([0.0, -1.0, 0.0]))
    mid = start + l1 * (cos_a[:, None] * n + sin_a[:, None] * b)
    end = start + d[:, None] * n
    return mid, end


def smoothstep5(x: np.ndarray) -> np.ndarray:
    """Quintic (minimum-jerk) ease from 0 to 1: zero velocity and acceleration at both ends."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (x * (6 * x - 15) + 10)


def interpolate_keys(frames: np.ndarray, keys: list[tuple[int, np.ndarray]]) -> np.ndarray:
    """Values at ``frames`` from (frame, value) keys with minimum-jerk segments between them."""
    kf = np.array([k for k, _ in keys], dtype=np.float64)
    kv = np.stack([np.asarray(v, dtype=np.float64) for _, v in keys])
    f = np.asarray(frames, dtype=np.float64)
    i = np.clip(np.searchsorted(kf, f, side="right") - 1, 0, len(kf) - 1)
    j = np.minimum(i + 1, len(kf) - 1)
    span = np.maximum(kf[j] - kf[i], 1e-9)
    w = np.where(j > i, smoothstep5((f - kf[i]) / span), 0.0)
    w = w.reshape((-1,) + (1,) * (kv.ndim - 1))
    return kv[i] * (1 - w) + kv[j] * w


def soft_clip(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """A smooth (C-infinity) clip of ``x`` into (lo, hi), close to identity in the middle."""
    mid, half = (hi + lo) / 2, (hi - lo) / 2
    return mid + half * np.tanh((np.asarray(x, dtype=np.float64) - mid) / half)
