"""Two quaternion operations in plain numpy, for speed on long streams.

scipy 1.17's ``Rotation.__mul__`` and ``Slerp`` cost about 30 ms and 95 ms per 60k frames
(its array-API layer), which alone would spend the pipeline's time budget; these do the same
maths in 1-3 ms. ``tests/augment/test_quat.py`` checks them against scipy (parity test).
Quaternions are (x, y, z, w), scalar last, as everywhere in the project.
"""

from __future__ import annotations

import numpy as np


def multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a ⊗ b (the rotation b, then a), broadcasting over leading axes.

    Same as ``(Rotation.from_quat(a) * Rotation.from_quat(b)).as_quat()`` up to sign.
    """
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def slerp_frames(q: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(M, 4) rotations at continuous frame indices ``c`` of the (N, 4) sequence ``q``.

    Spherical linear interpolation between frames ``floor(c)`` and ``floor(c) + 1`` along the
    shorter arc, as ``Slerp(np.arange(N), Rotation.from_quat(q))(c)`` (up to sign).
    """
    q = np.asarray(q, np.float64)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    c = np.asarray(c, np.float64)
    i0 = np.clip(np.floor(c).astype(np.int64), 0, q.shape[0] - 2)
    f = (c - i0)[:, None]
    q0, q1 = q[i0], q[i0 + 1]
    dot = np.sum(q0 * q1, axis=1, keepdims=True)
    q1 = np.where(dot < 0.0, -q1, q1)
    dot = np.minimum(np.abs(dot), 1.0)
    theta = np.arccos(dot)
    sin = np.sin(theta)
    small = sin < 1e-6
    safe = np.where(small, 1.0, sin)
    w0 = np.where(small, 1.0 - f, np.sin((1.0 - f) * theta) / safe)
    w1 = np.where(small, f, np.sin(f * theta) / safe)
    out = w0 * q0 + w1 * q1
    return out / np.linalg.norm(out, axis=1, keepdims=True)
