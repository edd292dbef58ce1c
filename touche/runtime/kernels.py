"""Compiled inner loops of the runtime's per-frame paths (numba), with their numpy twins.

The loops: the defence network's blended hidden layers (:func:`blended_layer`), the decoding
of its output into a pose (:func:`decode_output`, twin of the definition in
:mod:`touche.features.defence`), the gesture recogniser's streaming dilated convolution
(:func:`dilated_layer`, :func:`push_row`), and the fight's collision query of a blade against
every capsule of a body (:func:`segment_capsules`).

The defence network's hidden layers are products of a vector that is mostly 0 after the ReLU
with a (in, K·out) matrix of every grid point's weights, followed by the blend over the K grid
points. In numpy that costs a ``nonzero``, a gather of the needed rows (a copy) and several
small calls, each paying ~2 µs with the caches cold from streaming the weights; the compiled
loop reads each needed row once and blends in place. Both compute

    out[o] = act(Σ_k w[k] · Σ_i h[i] · W[i, k·out + o] + wb[o])

over the rows with ``h[i] != 0`` only (the others add 0), in float32; they differ by float32
rounding only (the order of the sums).

numba is a dependency; when it cannot be imported (a platform without its wheels) the numpy
twin is used and :data:`HAVE_NUMBA` is false. The compiled code is cached beside this module
(``__pycache__``), so only the first run on a machine compiles (~1 s).
"""

from __future__ import annotations

import numpy as np

from touche.features import defence as F
from touche.features.defence import EPS
from touche.geometry import closest_points_segments

try:
    from numba import njit
except ImportError:  # numba missing or too old for this numpy: the numpy twins run
    njit = None

HAVE_NUMBA = njit is not None


def blended_layer_numpy(h: np.ndarray, w: np.ndarray, cat: np.ndarray, wb: np.ndarray, relu: bool, *, sparse: bool = True) -> np.ndarray:
    """(out,) float32: the blended layer in numpy.

    With ``sparse`` it reads only the rows of non-zero ``h`` when most are 0 (a hidden layer's
    input after the ReLU); without, one dense product (the first layer, whose input is dense).
    """
    nz = h.nonzero()[0] if sparse else None
    if nz is not None and 2 * nz.shape[0] < h.shape[0]:
        h, cat = h[nz], cat[nz]
    out = w @ (h @ cat).reshape(w.shape[0], -1)
    out += wb
    if relu:
        np.maximum(out, 0.0, out=out)
    return out


if HAVE_NUMBA:

    @njit(cache=True, nogil=True)
    def _blended_layer_compiled(h, w, cat, wb, relu):
        n_in, kn = cat.shape
        k_grid = w.shape[0]
        n_out = kn // k_grid
        acc = np.zeros(kn, np.float32)
        for i in range(n_in):
            hi = h[i]
            if hi != 0.0:
                for j in range(kn):
                    acc[j] += hi * cat[i, j]
        out = np.empty(n_out, np.float32)
        for o in range(n_out):
            s = np.float32(0.0)
            for k in range(k_grid):
                s += w[k] * acc[k * n_out + o]
            s += wb[o]
            if relu and s < 0.0:
                s = np.float32(0.0)
            out[o] = s
        return out


def blended_layer(h: np.ndarray, w: np.ndarray, cat: np.ndarray, wb: np.ndarray, relu: bool, *, compiled: bool = True) -> np.ndarray:
    """(out,) float32 ``act(Σ_k w_k (h W_k) + wb)`` for one frame.

    ``h`` (in,) float32, ``w`` (K,) float32 grid weights, ``cat`` (in, K·out) float32
    C-contiguous (grid point k's weights in columns ``k·out .. (k+1)·out``), ``wb`` (out,) the
    blended bias. ``compiled=False`` (or no numba) runs the numpy twin.
    """
    if compiled and HAVE_NUMBA:
        return _blended_layer_compiled(h, w, cat, wb, bool(relu))
    return blended_layer_numpy(h, w, cat, wb, relu)


if HAVE_NUMBA:

    @njit(cache=True, nogil=True)
    def _decode_compiled(y, n_joints, blade_length, eps):
        p = np.empty((n_joints, 3))
        axes = np.empty((n_joints, 6))
        for j in range(n_joints):
            b = 9 * j
            for c in range(3):
                p[j, c] = y[b + c]
            x0, x1, x2 = np.float64(y[b + 3]), np.float64(y[b + 4]), np.float64(y[b + 5])
            y0, y1, y2 = np.float64(y[b + 6]), np.float64(y[b + 7]), np.float64(y[b + 8])
            n = max(np.sqrt(x0 * x0 + x1 * x1 + x2 * x2), eps)
            x0, x1, x2 = x0 / n, x1 / n, x2 / n
            d = x0 * y0 + x1 * y1 + x2 * y2
            y0, y1, y2 = y0 - d * x0, y1 - d * x1, y2 - d * x2
            n = max(np.sqrt(y0 * y0 + y1 * y1 + y2 * y2), eps)
            axes[j, 0], axes[j, 1], axes[j, 2] = x0, x1, x2
            axes[j, 3], axes[j, 4], axes[j, 5] = y0 / n, y1 / n, y2 / n
        b = 9 * n_joints
        sword = np.empty((2, 3))
        dx, dy, dz = np.float64(y[b + 3]), np.float64(y[b + 4]), np.float64(y[b + 5])
        n = max(np.sqrt(dx * dx + dy * dy + dz * dz), eps)
        for c, dc in enumerate((dx, dy, dz)):
            sword[0, c] = y[b + c]
            sword[1, c] = np.float64(y[b + c]) - blade_length * (dc / n)
        return p, axes, sword


def decode_output(y: np.ndarray, n_joints: int, blade_length: float, *, compiled: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`touche.features.defence.decode_output_one` (the definition) as one compiled loop.

    ``y`` (J·9 + 6,) float32 or float64 network output; returns float64 joint positions (J, 3),
    orthonormal X/Y axes (J, 6) and the blade [tip, hilt] (2, 3). ``compiled=False`` (or no
    numba) calls the definition itself.
    """
    if compiled and HAVE_NUMBA:
        return _decode_compiled(y, int(n_joints), float(blade_length), EPS)
    return F.decode_output_one(y, n_joints, blade_length)


# --- the gesture recogniser's streaming convolution -----------------------------------------
# Compiled only: their twin is StreamingConvNet's own numpy path (one product per layer over
# the whole shift register), which runs when these are None.
if HAVE_NUMBA:

    @njit(cache=True, nogil=True)
    def dilated_layer(ring_in, taps, bias, dilation, ring_out, shift):
        """One causal dilated convolution with ReLU for the newest frame, in place.

        ``ring_in`` (span, C_in) holds the layer's last ``span = (K - 1)·dilation + 1`` inputs,
        oldest first; ``taps`` (K, C_in, C_out) the kernel, oldest tap first; ``bias`` (C_out,).
        The output row goes into the newest row of ``ring_out`` (R, C_out), after shifting
        ``ring_out`` up by one row when ``shift`` (the next layer's ring; the last layer writes
        a (1, C) row with ``shift`` off). Only the K taps' rows are read and zero inputs (after
        the previous ReLU) are skipped; sums are float64.
        """
        k, c_in, c_out = taps.shape
        if shift:
            for r in range(ring_out.shape[0] - 1):
                ring_out[r, :] = ring_out[r + 1, :]
        acc = bias.astype(np.float64)
        for t in range(k):
            r = t * dilation
            for c in range(c_in):
                v = ring_in[r, c]
                if v != 0.0:
                    for o in range(c_out):
                        acc[o] += v * taps[t, c, o]
        last = ring_out.shape[0] - 1
        for o in range(c_out):
            ring_out[last, o] = acc[o] if acc[o] > 0.0 else 0.0

    @njit(cache=True, nogil=True)
    def push_row(ring, row):
        """Shift ``ring`` (R, C) up by one row and write ``row`` (C,) as its newest row."""
        n = ring.shape[0]
        for r in range(n - 1):
            ring[r, :] = ring[r + 1, :]
        for c in range(ring.shape[1]):
            ring[n - 1, c] = row[c]

else:
    dilated_layer = push_row = None


# --- collision: one segment against many capsules -------------------------------------------
def segment_capsules_numpy(p: np.ndarray, q: np.ndarray, a: np.ndarray, b: np.ndarray, radius: np.ndarray) -> tuple[int, float, float, float]:
    """The capsule nearest to the segment [p, q]: (index, clearance, s, u).

    ``a``, ``b`` (N, 3) are the capsules' axis ends and ``radius`` (N,) their radii; the
    clearance is the segments' distance minus the radius (< 0: they touch), ``s`` and ``u`` in
    [0, 1] the closest points' parameters along [p, q] and along [a, b]. Numpy twin of the
    compiled loop (:func:`touche.geometry.closest_points_segments` over every capsule).
    """
    p, q = np.asarray(p, np.float64), np.asarray(q, np.float64)
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    c1, c2, dist = closest_points_segments(p[None], q[None], a, b)
    i = int(np.argmin(dist - radius))
    s = segment_parameter(c1[i], p, q)
    u = segment_parameter(c2[i], a[i], b[i])
    return i, float(dist[i] - radius[i]), s, u


def segment_parameter(c: np.ndarray, p: np.ndarray, q: np.ndarray) -> float:
    """Where along [p, q] (0 at p, 1 at q) the point of the segment ``c`` lies."""
    c, p, q = np.asarray(c, np.float64), np.asarray(p, np.float64), np.asarray(q, np.float64)
    d = q - p
    n = float(d @ d)
    return float(np.clip((c - p) @ d / n, 0.0, 1.0)) if n > 1e-12 else 0.0


if HAVE_NUMBA:

    @njit(cache=True, nogil=True)
    def _segment_capsules_compiled(p, q, a, b, radius):
        d1x, d1y, d1z = q[0] - p[0], q[1] - p[1], q[2] - p[2]
        aa = d1x * d1x + d1y * d1y + d1z * d1z
        best, best_c, best_s, best_u = -1, np.inf, 0.0, 0.0
        for i in range(a.shape[0]):
            d2x, d2y, d2z = b[i, 0] - a[i, 0], b[i, 1] - a[i, 1], b[i, 2] - a[i, 2]
            rx, ry, rz = p[0] - a[i, 0], p[1] - a[i, 1], p[2] - a[i, 2]
            e = d2x * d2x + d2y * d2y + d2z * d2z
            f = d2x * rx + d2y * ry + d2z * rz
            c = d1x * rx + d1y * ry + d1z * rz
            bb = d1x * d2x + d1y * d2y + d1z * d2z
            denom = aa * e - bb * bb
            # Ericson 5.1.9, the branches of touche.geometry.closest_points_segment_pair
            s = min(max((bb * f - c * e) / denom, 0.0), 1.0) if denom > 1e-12 else 0.0
            if aa <= 1e-12:
                s = 0.0
            t = (bb * s + f) / e if e > 1e-12 else 0.0
            tc = min(max(t, 0.0), 1.0)
            if t < 0.0 or t > 1.0:
                s = min(max((tc * bb - c) / aa, 0.0), 1.0) if aa > 1e-12 else 0.0
            t = tc
            if aa <= 1e-12:
                t = min(max(f / e, 0.0), 1.0) if e > 1e-12 else 0.0
            dx = (p[0] + d1x * s) - (a[i, 0] + d2x * t)
            dy = (p[1] + d1y * s) - (a[i, 1] + d2y * t)
            dz = (p[2] + d1z * s) - (a[i, 2] + d2z * t)
            clearance = np.sqrt(dx * dx + dy * dy + dz * dz) - radius[i]
            if clearance < best_c:
                best, best_c, best_s, best_u = i, clearance, s, t
        return best, best_c, best_s, best_u


def segment_capsules(p: np.ndarray, q: np.ndarray, a: np.ndarray, b: np.ndarray, radius: np.ndarray, *,
                     compiled: bool = True) -> tuple[int, float, float, float]:
    """:func:`segment_capsules_numpy` as one compiled loop (float64 arrays, C-contiguous)."""
    if compiled and HAVE_NUMBA:
        i, c, s, u = _segment_capsules_compiled(p, q, a, b, radius)
        return int(i), float(c), float(s), float(u)
    return segment_capsules_numpy(p, q, a, b, radius)
