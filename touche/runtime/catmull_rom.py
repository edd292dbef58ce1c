"""Tensor-product Catmull-Rom blending weights over a regular 3-D grid.

The defence model keeps one set of network weights per point of a grid laid over the
interaction region; for each frame the sets are blended with these weights, computed at the
player's blade tip. One axis of ``n`` points spans ``[lo, lo + size]``; a coordinate maps to
the grid unit ``u = (x - lo) / size * (n - 1)``, **clamped to [0, n - 1]** (the region's edges:
outside the region the blend stays at the edge's value).

Catmull-Rom interpolation through points ``i - 1, i, i + 1, i + 2`` is the Keys cubic kernel
with ``a = -1/2``, so the weight of point ``j`` is ``k(u - j)`` with::

    k(d) = 1.5|d|³ - 2.5|d|² + 1           |d| < 1
    k(d) = -0.5|d|³ + 2.5|d|² - 4|d| + 2   1 <= |d| < 2
    k(d) = 0                               otherwise

At the ends the missing neighbours (points -1 and n) repeat the end points, so their weights
go to the end points: ``w_0 += k(u + 1)``, ``w_{n-1} += k(u - n)``. The weights sum to one,
are 1 at their own grid point and 0 at every other one (so a grid point's set is reproduced
exactly there) and are C¹ in ``u`` inside the region. An axis of **two points** becomes a
cubic ease between them (``w_1 = (t + 3t² - 2t³) / 2``, ``w_0 = 1 - w_1``); an axis of **one
point** gives that point weight 1. The 3-D weight of point (a, b, c) is ``wx[a]·wy[b]·wz[c]``,
flattened in C order (x slowest). ``trainers/defence.py`` computes the same in torch (and in
the ONNX graph) with the same formula.
"""

from __future__ import annotations

import numpy as np


def kernel(d: np.ndarray) -> np.ndarray:
    """The Catmull-Rom (Keys, a = -1/2) kernel ``k(d)``."""
    a = np.abs(np.asarray(d, dtype=np.float64))
    a2, a3 = a * a, a * a * a
    inner = 1.5 * a3 - 2.5 * a2 + 1.0
    outer = -0.5 * a3 + 2.5 * a2 - 4.0 * a + 2.0
    return np.where(a < 1.0, inner, np.where(a < 2.0, outer, 0.0))


def grid_units(x: np.ndarray, lo: np.ndarray, size: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """(..., D) clamped grid coordinates of points ``x`` (..., D) in a region of ``shape`` points."""
    x = np.asarray(x, dtype=np.float64)
    n1 = np.asarray(shape, dtype=np.float64) - 1.0
    u = (x - np.asarray(lo, dtype=np.float64)) / np.asarray(size, dtype=np.float64) * n1
    return np.clip(u, 0.0, n1)


def axis_weights(u: np.ndarray, n: int) -> np.ndarray:
    """(..., n) weights of the ``n`` points of one axis at clamped grid coordinates ``u`` (...)."""
    u = np.asarray(u, dtype=np.float64)[..., None]
    j = np.arange(n, dtype=np.float64)
    w = kernel(u - j)
    w[..., 0] += kernel(u[..., 0] + 1.0)
    w[..., n - 1] += kernel(u[..., 0] - n)
    return w


def grid_weights(x: np.ndarray, lo: np.ndarray, size: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """(..., K) blending weights of the K = nx·ny·nz grid points at positions ``x`` (..., 3)."""
    u = grid_units(x, lo, size, shape)
    wx = axis_weights(u[..., 0], shape[0])
    wy = axis_weights(u[..., 1], shape[1])
    wz = axis_weights(u[..., 2], shape[2])
    w = wx[..., :, None, None] * wy[..., None, :, None] * wz[..., None, None, :]
    return w.reshape(w.shape[:-3] + (shape[0] * shape[1] * shape[2],))


def grid_points(lo: np.ndarray, size: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """(K, 3) positions of the grid points, in the order of :func:`grid_weights`."""
    lo, size = np.asarray(lo, dtype=np.float64), np.asarray(size, dtype=np.float64)
    axes = [lo[i] + size[i] * (np.linspace(0.0, 1.0, n) if n > 1 else np.zeros(1)) for i, n in enumerate(shape)]
    g = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    return g.reshape(-1, 3)


def _axis_weights_one(u: float, n: int) -> list[float]:
    """:func:`axis_weights` of one coordinate by the segment form (the runtime's fast path)."""
    if n == 1:
        return [1.0]
    i = min(int(u), n - 2)
    t = u - i
    t2 = t * t
    t3 = t2 * t
    w = [0.0] * n
    # points i-1 .. i+2 of the segment; the missing neighbours at the ends fold onto the end points
    w[max(i - 1, 0)] += 0.5 * (-t + 2 * t2 - t3)
    w[i] += 0.5 * (2 - 5 * t2 + 3 * t3)
    w[i + 1] += 0.5 * (t + 4 * t2 - 3 * t3)
    w[min(i + 2, n - 1)] += 0.5 * (t3 - t2)
    return w


def grid_weights_one(x, lo, size, shape: tuple[int, int, int], dtype=np.float64) -> np.ndarray:
    """(K,) :func:`grid_weights` of a single point (3,), without array overhead, as ``dtype``."""
    ws = []
    for v, lo_d, size_d, n in zip(x.tolist() if isinstance(x, np.ndarray) else x, lo, size, shape):
        u = (float(v) - lo_d) / size_d * (n - 1) if n > 1 else 0.0
        ws.append(_axis_weights_one(min(max(u, 0.0), n - 1.0), n))
    wx, wy, wz = ws
    return np.array([a * b * c for a in wx for b in wy for c in wz], dtype=dtype)
