"""Compiled inner loops of the runtime's per-frame paths (numba), with their numpy twins.

The loops: the defence network's blended hidden layers (:func:`blended_layer`), the decoding
of its output into a pose (:func:`decode_output`, twin of the definition in
:mod:`touche.features.defence`), the gesture recogniser's streaming dilated convolution
(:func:`conv_stack`), and the fight's collision query of a blade against
every capsule of a body (:func:`segment_capsules`) and its bone-keeping interpolation between
animation frames (:func:`interpolate_bones`).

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
    def _shift_in(ring, row, relu):
        """Shift ``ring`` (R, C) up by one row and write ``row`` (C,) as its newest, ReLU'd if asked."""
        last = ring.shape[0] - 1
        for r in range(last):
            ring[r, :] = ring[r + 1, :]
        for c in range(ring.shape[1]):
            v = row[c]
            ring[last, c] = v if not relu or v > 0.0 else 0.0

    @njit(cache=True, nogil=True)
    def _dilated_taps(ring_in, w, bias, dilation):
        """(C_out,) float64: one causal dilated convolution of the newest frame, before the ReLU."""
        k, c_in, c_out = w.shape
        acc = np.empty(c_out, np.float64)
        for o in range(c_out):
            acc[o] = bias[o]
        for t in range(k):
            r = t * dilation
            for c in range(c_in):
                v = ring_in[r, c]
                if v != 0.0:
                    for o in range(c_out):
                        acc[o] += v * w[t, c, o]
        return acc

    @njit(cache=True, nogil=True)
    def conv_stack(row, rings, taps, biases, dilations, out):
        """A whole stack of causal dilated convolutions with ReLU for the newest frame, in one call.

        ``row`` (C,) is the newest input, pushed into ``rings[0]`` (each ring shifts up by one row
        before its newest row is written). ``rings``, ``taps`` and ``biases`` are tuples with one
        entry per layer: ring i (span_i, C_in) holds layer i's last ``span = (K - 1)·dilation + 1``
        inputs, oldest first; taps i (K, C_in, C_out) its kernel, oldest tap first; bias i
        (C_out,); ``dilations`` (n,) int64. Layer i writes into the newest row of
        ``rings[i + 1]``, the last layer into ``out`` (C_out,). Only the K taps' rows are read
        and zero inputs (after the previous ReLU) are skipped; sums are float64.
        """
        _shift_in(rings[0], row, False)
        n_layers = len(rings)
        for i in range(n_layers):
            acc = _dilated_taps(rings[i], taps[i], biases[i], dilations[i])
            if i + 1 < n_layers:
                _shift_in(rings[i + 1], acc, True)
            else:
                for o in range(acc.shape[0]):
                    out[o] = acc[o] if acc[o] > 0.0 else 0.0

else:
    conv_stack = None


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


# --- the fight's 90 Hz poses between 30 fps keyframes ---------------------------------------
def interpolate_bones_numpy(pa: np.ndarray, pb: np.ndarray, w: float, parents: np.ndarray) -> np.ndarray:
    """(J, 3) joint positions between two poses that keep bone lengths: each bone's direction is
    the normalised lerp of its two directions, its length the lerp of its two lengths, placed
    from the (already interpolated) parent; joints whose parent is the root (the pelvis over
    the floor) and the root itself are lerped. ``parents`` (J,) int, parents first."""
    out = pa + w * (pb - pa)
    for j in range(pa.shape[0]):
        par = int(parents[j])
        if par <= 0:
            continue
        da, db = pa[j] - pa[par], pb[j] - pb[par]
        la, lb = float(np.sqrt(da @ da)), float(np.sqrt(db @ db))
        d = da + w * (db - da)
        n = float(np.sqrt(d @ d))
        if n > 1e-12:
            out[j] = out[par] + d * ((la + w * (lb - la)) / n)
    return out


if HAVE_NUMBA:

    @njit(cache=True, nogil=True)
    def _interpolate_bones_compiled(pa, pb, w, parents):
        n_j = pa.shape[0]
        out = np.empty((n_j, 3))
        for j in range(n_j):
            for c in range(3):
                out[j, c] = pa[j, c] + w * (pb[j, c] - pa[j, c])
        for j in range(n_j):
            par = parents[j]
            if par <= 0:
                continue
            la = lb = n = 0.0
            d = np.empty(3)
            for c in range(3):
                a = pa[j, c] - pa[par, c]
                b = pb[j, c] - pb[par, c]
                la += a * a
                lb += b * b
                d[c] = a + w * (b - a)
                n += d[c] * d[c]
            n = np.sqrt(n)
            if n > 1e-12:
                s = (np.sqrt(la) + w * (np.sqrt(lb) - np.sqrt(la))) / n
                for c in range(3):
                    out[j, c] = out[par, c] + d[c] * s
        return out


def interpolate_bones(pa: np.ndarray, pb: np.ndarray, w: float, parents: np.ndarray, *, compiled: bool = True) -> np.ndarray:
    """:func:`interpolate_bones_numpy` as one compiled loop (float64 (J, 3), parents int64)."""
    if compiled and HAVE_NUMBA:
        return _interpolate_bones_compiled(pa, pb, float(w), parents)
    return interpolate_bones_numpy(pa, pb, w, parents)


# --- the fight: a network pose put back on the skeleton's bone lengths ----------------------
# (touche.runtime.rigid documents the method; chain: joints fitted by direction, parents first;
#  arms: (shoulder, elbow, wrist) rows solved by two-bone IK; sword_hand: the wrist holding the
#  blade, or -1)
def rigid_fit_numpy(pred, axes, sword, parents, length, chain, arms, sword_hand):
    """(positions (J, 3), axes (J, 6), sword (2, 3)) of a pose fitted to the bone lengths."""
    p = pred.copy()
    p[0, 1] = 0.0  # the root is the floor point between the feet
    for j in chain:
        par = parents[j]
        d = pred[j] - p[par]
        n = float(np.sqrt(d @ d))
        if n > 1e-9:
            p[j] = p[par] + d * (length[j] / n)
    axes = axes.copy()
    sword = sword.copy()
    for s, e, w in arms:
        elbow, wrist = _two_bone_numpy(p[s], pred[e], pred[w], float(length[e]), float(length[w]))
        if w == sword_hand:
            sword += wrist - pred[w]
        _swing_numpy(axes, s, pred[e] - pred[s], elbow - p[s])
        _swing_numpy(axes, e, pred[w] - pred[e], wrist - elbow)
        p[e], p[w] = elbow, wrist
    return p, axes, sword


def _two_bone_numpy(s, hint, target, l1, l2):
    d = target - s
    dist = float(np.sqrt(d @ d))
    u = d / dist if dist > 1e-9 else np.array([0.0, -1.0, 0.0])
    dist = min(max(dist, abs(l1 - l2) + 1e-6), l1 + l2 - 1e-6)
    a = (l1 * l1 - l2 * l2 + dist * dist) / (2.0 * dist)
    h = float(np.sqrt(max(l1 * l1 - a * a, 0.0)))
    v = hint - s
    v = v - (v @ u) * u
    n = float(np.sqrt(v @ v))
    if n > 1e-9:
        v = v / n
    else:  # the hint on the line: any perpendicular
        v = np.cross(u, [0.0, 0.0, 1.0] if abs(u[2]) < 0.9 else [1.0, 0.0, 0.0])
        v = v / np.sqrt(v @ v)
    return s + a * u + h * v, s + u * dist


def _swing_numpy(axes, joint, old, new):
    """Turn ``joint``'s X/Y axes (in place) by the shortest rotation taking ``old`` to ``new``."""
    a, b = old / max(float(np.sqrt(old @ old)), 1e-9), new / max(float(np.sqrt(new @ new)), 1e-9)
    k = np.cross(a, b)
    sn, c = float(np.sqrt(k @ k)), float(a @ b)
    if sn < 1e-9:
        return
    k = k / sn
    for lo in (0, 3):
        v = axes[joint, lo:lo + 3].copy()
        axes[joint, lo:lo + 3] = v * c + np.cross(k, v) * sn + k * (k @ v) * (1.0 - c)


if HAVE_NUMBA:

    @njit(cache=True, nogil=True)
    def _unit3(x, y, z):
        n = np.sqrt(x * x + y * y + z * z)
        if n < 1e-9:
            return 0.0, 0.0, 0.0, 0.0
        return x / n, y / n, z / n, n

    @njit(cache=True, nogil=True)
    def _swing_compiled(axes, joint, ox, oy, oz, nx, ny, nz):
        ax, ay, az, na = _unit3(ox, oy, oz)
        bx, by, bz, nb = _unit3(nx, ny, nz)
        if na == 0.0 or nb == 0.0:
            return
        kx, ky, kz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
        sn = np.sqrt(kx * kx + ky * ky + kz * kz)
        c = ax * bx + ay * by + az * bz
        if sn < 1e-9:
            return
        kx, ky, kz = kx / sn, ky / sn, kz / sn
        for lo in (0, 3):
            vx, vy, vz = axes[joint, lo], axes[joint, lo + 1], axes[joint, lo + 2]
            kv = kx * vx + ky * vy + kz * vz
            cx, cy, cz = ky * vz - kz * vy, kz * vx - kx * vz, kx * vy - ky * vx
            axes[joint, lo] = vx * c + cx * sn + kx * kv * (1.0 - c)
            axes[joint, lo + 1] = vy * c + cy * sn + ky * kv * (1.0 - c)
            axes[joint, lo + 2] = vz * c + cz * sn + kz * kv * (1.0 - c)

    @njit(cache=True, nogil=True)
    def _rigid_fit_compiled(pred, axes_in, sword_in, parents, length, chain, arms, sword_hand):
        p = pred.copy()
        p[0, 1] = 0.0
        for j in chain:
            par = parents[j]
            dx, dy, dz = pred[j, 0] - p[par, 0], pred[j, 1] - p[par, 1], pred[j, 2] - p[par, 2]
            n = np.sqrt(dx * dx + dy * dy + dz * dz)
            if n > 1e-9:
                f = length[j] / n
                p[j, 0], p[j, 1], p[j, 2] = p[par, 0] + dx * f, p[par, 1] + dy * f, p[par, 2] + dz * f
        axes = axes_in.copy()
        sword = sword_in.copy()
        for r in range(arms.shape[0]):
            s, e, w = arms[r, 0], arms[r, 1], arms[r, 2]
            l1, l2 = length[e], length[w]
            ux, uy, uz, dist = _unit3(pred[w, 0] - p[s, 0], pred[w, 1] - p[s, 1], pred[w, 2] - p[s, 2])
            if dist == 0.0:
                ux, uy, uz = 0.0, -1.0, 0.0
            dist = min(max(dist, abs(l1 - l2) + 1e-6), l1 + l2 - 1e-6)
            a = (l1 * l1 - l2 * l2 + dist * dist) / (2.0 * dist)
            h = np.sqrt(max(l1 * l1 - a * a, 0.0))
            vx, vy, vz = pred[e, 0] - p[s, 0], pred[e, 1] - p[s, 1], pred[e, 2] - p[s, 2]
            vu = vx * ux + vy * uy + vz * uz
            vx, vy, vz, n = _unit3(vx - vu * ux, vy - vu * uy, vz - vu * uz)
            if n == 0.0:  # the hint on the line: any perpendicular
                if abs(uz) < 0.9:
                    vx, vy, vz, n = _unit3(uy, -ux, 0.0)
                else:
                    vx, vy, vz, n = _unit3(0.0, uz, -uy)
            ex, ey, ez = p[s, 0] + a * ux + h * vx, p[s, 1] + a * uy + h * vy, p[s, 2] + a * uz + h * vz
            wx, wy, wz = p[s, 0] + ux * dist, p[s, 1] + uy * dist, p[s, 2] + uz * dist
            if w == sword_hand:
                for k in range(2):
                    sword[k, 0] += wx - pred[w, 0]
                    sword[k, 1] += wy - pred[w, 1]
                    sword[k, 2] += wz - pred[w, 2]
            _swing_compiled(axes, s, pred[e, 0] - pred[s, 0], pred[e, 1] - pred[s, 1], pred[e, 2] - pred[s, 2],
                            ex - p[s, 0], ey - p[s, 1], ez - p[s, 2])
            _swing_compiled(axes, e, pred[w, 0] - pred[e, 0], pred[w, 1] - pred[e, 1], pred[w, 2] - pred[e, 2],
                            wx - ex, wy - ey, wz - ez)
            p[e, 0], p[e, 1], p[e, 2] = ex, ey, ez
            p[w, 0], p[w, 1], p[w, 2] = wx, wy, wz
        return p, axes, sword


def rigid_fit(pred, axes, sword, parents, length, chain, arms, sword_hand, *, compiled: bool = True):
    """:func:`rigid_fit_numpy` as one compiled loop (float64 arrays, int64 index arrays)."""
    if compiled and HAVE_NUMBA:
        return _rigid_fit_compiled(pred, axes, sword, parents, length, chain, arms, sword_hand)
    return rigid_fit_numpy(pred, axes, sword, parents, length, chain, arms, sword_hand)
