"""Gap filling of marker trajectories: spline, pattern (donor) and rigid-body (Kabsch).

Glossary: ``P`` positions (T, M, 3) in metres with NaN gaps; a gap is a run of missing frames
``[start, stop)`` of one marker. Every function fills in place and returns what it filled, so
the pipeline (``clean.py``) can report frames filled per method and per marker.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.interpolate import make_interp_spline, make_smoothing_spline


def find_gaps(missing: np.ndarray) -> list[tuple[int, int]]:
    """Runs ``[start, stop)`` of True in a (T,) bool array."""
    m = np.concatenate([[False], np.asarray(missing, dtype=bool), [False]])
    d = np.diff(m.astype(np.int8))
    starts = np.flatnonzero(d == 1)
    stops = np.flatnonzero(d == -1)
    return list(zip(starts.tolist(), stops.tolist()))


def interior(gap: tuple[int, int], n: int) -> bool:
    """A gap with valid frames on both sides (not touching the clip's start or end)."""
    return gap[0] > 0 and gap[1] < n


# --- spline ---------------------------------------------------------------------------------
def spline_context(valid: np.ndarray, gap: tuple[int, int], min_each_side: int) -> np.ndarray | None:
    """Frames to seed the spline of one gap, after Nexus's pipeline rule, or None.

    Nexus's Woltring fill looks for (gap length / 2) + 5 valid frames on each side of the gap
    and accepts down to 5 on either side. Here the nearest valid frames are taken (within twice
    the wanted span, so flickering markers still qualify) and fewer than ``min_each_side`` on
    either side rejects the fill.
    """
    s, e = gap
    n = valid.shape[0]
    want = (e - s) // 2 + 5
    before = np.flatnonzero(valid[max(0, s - 2 * want) : s]) + max(0, s - 2 * want)
    after = np.flatnonzero(valid[e : min(n, e + 2 * want)]) + e
    before, after = before[-want:], after[:want]
    if len(before) < min_each_side or len(after) < min_each_side:
        return None
    return np.concatenate([before, after])


def fill_spline(
    P: np.ndarray, i: int, gap: tuple[int, int], max_gap: int, min_each_side: int, kind: str = "gcv"
) -> int:
    """Fill one gap of marker ``i`` by a spline through the context frames.

    ``kind`` ``"gcv"`` (default): a cubic smoothing spline whose smoothing is chosen by
    generalised cross-validation (``scipy.interpolate.make_smoothing_spline``), the idea of
    Woltring's GCVSPL that Nexus uses (there quintic); it does not chase the measurement noise
    of the context. ``"quintic"``: the interpolating quintic through the context. Returns the
    frames filled (0 when the gap is too long or its context too thin).
    """
    s, e = gap
    if e - s > max_gap or not interior(gap, P.shape[0]):
        return 0
    valid = ~np.isnan(P[:, i, 0])
    ctx = spline_context(valid, gap, min_each_side)
    if ctx is None:
        return 0
    x = ctx.astype(np.float64)
    q = np.arange(s, e, dtype=np.float64)
    if kind == "gcv" and len(ctx) >= 5:
        P[s:e, i] = _gcv_fill(tuple((ctx - s).tolist()), e - s, P[ctx, i])
    else:
        k = int(min(5, len(ctx) - 1))
        k -= 1 - k % 2  # odd degrees keep the not-a-knot interpolation symmetric
        P[s:e, i] = make_interp_spline(x, P[ctx, i], k=k)(q)
    return e - s


# smoothing weights tried by the GCV search (x in frames); the spline's penalty is lam * int f''^2
GCV_LAMBDAS = np.logspace(-4, 5, 28)


@lru_cache(maxsize=4096)
def _smoothers(rel_ctx: tuple[int, ...], length: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hat matrices H (K, n, n), gap evaluators E (K, L, n) and traces of a context pattern.

    A smoothing spline is linear in the data, so fitting it to the identity gives the matrices
    once per pattern of context frames; gaps of the same shape (most of them) share them.
    """
    x = np.asarray(rel_ctx, dtype=np.float64)
    n = len(x)
    q = np.arange(length, dtype=np.float64)
    eye = np.eye(n)
    H = np.empty((len(GCV_LAMBDAS), n, n))
    E = np.empty((len(GCV_LAMBDAS), length, n))
    for k, lam in enumerate(GCV_LAMBDAS):
        spl = make_smoothing_spline(x, eye, lam=lam)
        H[k], E[k] = spl(x), spl(q)
    return H, E, np.trace(H, axis1=1, axis2=2)


def _gcv_fill(rel_ctx: tuple[int, ...], length: int, y: np.ndarray) -> np.ndarray:
    """(L, 3) the gap from the GCV-best smoothing spline of the context samples y (n, 3)."""
    H, E, tr = _smoothers(rel_ctx, length)
    n = len(rel_ctx)
    rss = np.sum((y[None] - H @ y[None]) ** 2, axis=(1, 2))
    gcv = n * rss / np.maximum(n - tr, 1e-9) ** 2
    return E[int(np.argmin(gcv))] @ y


# --- pattern fill from a donor -------------------------------------------------------------
def fill_pattern(P: np.ndarray, i: int, donor: int, gap: tuple[int, int], max_gap: int) -> int:
    """Nexus's pattern fill: the target's linear interpolation plus the donor's deviation from
    its own linear interpolation, ``F(t) = V_F(t) - V_D(t) + D(t)``. Refused when the donor has
    a gap inside the region or either is missing at the frames around the gap.
    """
    s, e = gap
    if e - s > max_gap or not interior(gap, P.shape[0]):
        return 0
    t0, t1 = s - 1, e
    d = P[t0 : t1 + 1, donor]
    if np.isnan(d).any() or np.isnan(P[[t0, t1], i]).any():
        return 0
    w = ((np.arange(s, e) - t0) / (t1 - t0))[:, None]
    v_f = P[t0, i] * (1 - w) + P[t1, i] * w
    v_d = P[t0, donor] * (1 - w) + P[t1, donor] * w
    P[s:e, i] = v_f - v_d + P[s:e, donor]
    return e - s


def choose_donor(P: np.ndarray, i: int, gap: tuple[int, int], candidates: list[int]) -> int | None:
    """The nearest candidate valid over the gap and its two ends (rotation of the segment moves
    a near donor least relative to the target, so it predicts it best)."""
    s, e = gap
    lo, hi = max(0, s - 1), min(P.shape[0], e + 1)
    best, best_d = None, np.inf
    for j in candidates:
        if j == i or np.isnan(P[lo:hi, j, 0]).any():
            continue
        ends = [t for t in (s - 1, e) if 0 <= t < P.shape[0] and not np.isnan(P[t, i, 0])]
        if not ends:
            continue
        d = float(np.mean([np.linalg.norm(P[t, i] - P[t, j]) for t in ends]))
        if d < best_d:
            best, best_d = j, d
    return best


# --- rigid-body fill (Kabsch) --------------------------------------------------------------
def kabsch(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rotations R (L, 3, 3) and centroids so that ``B ≈ R (A - a) + b`` for point sets (L, K, 3).

    ``A`` may be (K, 3) (one reference for every frame). Proper rotations only (det +1).
    """
    A = np.broadcast_to(A, B.shape)
    a, b = A.mean(axis=-2), B.mean(axis=-2)
    H = np.einsum("lki,lkj->lij", A - a[:, None], B - b[:, None])
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.einsum("lij,ljk->lik", U, Vt)))
    D = np.zeros_like(H)
    D[:, 0, 0], D[:, 1, 1], D[:, 2, 2] = 1.0, 1.0, d
    R = np.einsum("lji,ljk,lkm->lim", Vt, D, np.swapaxes(U, -1, -2))
    return R, a, b


def fill_rigid(
    P: np.ndarray, i: int, gap: tuple[int, int], cluster: list[int], min_donors: int = 3, max_gap: int | None = None
) -> int:
    """Fill marker ``i`` as a rigid part of ``cluster`` (>= ``min_donors`` markers valid over the gap).

    The target's place relative to the donors is taken at the valid frame just before the gap
    and at the one just after (where target and donors are all present); with both, the two
    predictions are blended linearly across the gap so slow drift of the cluster is shared.
    """
    s, e = gap
    n = P.shape[0]
    if max_gap is not None and e - s > max_gap:
        return 0
    donors = [j for j in cluster if j != i and not np.isnan(P[s:e, j, 0]).any()]
    if len(donors) < min_donors:
        return 0
    refs = []
    for r in (s - 1, e):
        if 0 <= r < n and not np.isnan(P[r, [i, *donors], 0]).any():
            refs.append(r)
    if not refs:
        ok = ~np.isnan(P[:, [i, *donors], 0]).any(axis=1)
        cand = np.flatnonzero(ok)
        if len(cand) == 0:
            return 0
        refs = [int(cand[np.argmin(np.abs(cand - s))])]
    B = P[s:e][:, donors]  # (L, K, 3)
    preds = []
    for r in refs:
        R, a, b = kabsch(P[r, donors], B)
        preds.append(np.einsum("lij,j->li", R, P[r, i] - a[0]) + b)
    if len(preds) == 2:
        w = ((np.arange(s, e) - (s - 1)) / (e - (s - 1)))[:, None]
        P[s:e, i] = preds[0] * (1 - w) + preds[1] * w
    else:
        P[s:e, i] = preds[0]
    return e - s


def fill_two_donors(P: np.ndarray, i: int, gap: tuple[int, int], cluster: list[int], max_offset: float = 0.06) -> int:
    """Fill marker ``i`` from the two members of its cluster valid over the gap.

    Two markers fix the segment but for its roll about their line: the target is carried by
    the smallest rotation turning the donors' line from a reference frame (just before the
    gap, else just after) to each frame. Exact when the segment does not roll about that line,
    off by (distance from the line) x (roll) otherwise, so it is used only for targets within
    ``max_offset`` of the line (a blade's markers lie along it). Returns the frames filled.
    """
    s, e = gap
    n = P.shape[0]
    donors = [j for j in cluster if j != i and not np.isnan(P[s:e, j, 0]).any()]
    if len(donors) < 2:
        return 0
    # the pair furthest apart gives the best-defined line
    a, b = max(
        ((x, y) for k, x in enumerate(donors) for y in donors[k + 1 :]),
        key=lambda xy: np.nanmedian(np.linalg.norm(P[:, xy[0]] - P[:, xy[1]], axis=-1)),
    )
    refs = [r for r in (s - 1, e) if 0 <= r < n and not np.isnan(P[r, [i, a, b], 0]).any()]
    if not refs:
        return 0
    r = refs[0]
    u_r = P[r, b] - P[r, a]
    L = np.linalg.norm(u_r)
    if L < 1e-6:
        return 0
    u_r /= L
    off = P[r, i] - P[r, a]
    if np.linalg.norm(off - (off @ u_r) * u_r) > max_offset:
        return 0
    u = P[s:e, b] - P[s:e, a]
    u /= np.maximum(np.linalg.norm(u, axis=-1, keepdims=True), 1e-12)
    axis = np.cross(u_r, u)
    sin = np.linalg.norm(axis, axis=-1)
    cos = u @ u_r
    k = np.where(sin[:, None] > 1e-12, axis / np.maximum(sin[:, None], 1e-12), 0.0)
    # Rodrigues: rotate ``off`` about k by the angle between u_r and u
    rot = off * cos[:, None] + np.cross(k, off) * sin[:, None] + k * (k @ off)[:, None] * (1 - cos[:, None])
    P[s:e, i] = P[s:e, a] + rot
    return e - s
