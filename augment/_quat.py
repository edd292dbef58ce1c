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
    q = np.asarray(q, np.float64)  # unit quaternions (the schema's tolerance is enough)
    c = np.asarray(c, np.float64)
    i0 = np.clip(c.astype(np.int64), 0, q.shape[0] - 2)  # floor: c >= 0
    f = c - i0
    q0, q1 = q[i0], q[i0 + 1]
    dot = np.einsum("ij,ij->i", q0, q1)
    sign = np.where(dot < 0.0, -1.0, 1.0)  # the shorter arc
    theta = np.arccos(np.minimum(np.abs(dot), 1.0))
    sin = np.sin(theta)
    small = sin < 1e-6  # (nearly) equal neighbours: linear weights
    inv = 1.0 / np.where(small, 1.0, sin)
    w0 = np.where(small, 1.0 - f, np.sin((1.0 - f) * theta) * inv)
    w1 = np.where(small, f, np.sin(f * theta) * inv) * sign
    out = w0[:, None] * q0 + w1[:, None] * q1
    out /= np.sqrt(np.einsum("ij,ij->i", out, out))[:, None]
    return out
