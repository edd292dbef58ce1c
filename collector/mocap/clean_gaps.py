"""Gap-filling predictors for marker trajectories: rigid body (Kabsch), pattern, spline, two markers.

Glossary: ``P`` positions (T, M, 3) in metres with NaN gaps; a gap or a *segment* is a run of
frames ``[start, stop)`` of one marker. Every predictor is pure: it returns the predicted
positions of the segments it is given and writes nothing, so the planner (``clean_fill.py``) can
run the same predictor on the real gap and on stretches of known data cut the same way (the
expected error of a fill), and choose.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.interpolate import CubicSpline, make_interp_spline

Segment = tuple[int, int]
MIN_LOW_RANK_FRAMES = 10  # a low-rank fit learns from at least this many frames


def find_gaps(missing: np.ndarray) -> list[tuple[int, int]]:
    """Runs ``[start, stop)`` of True in a (T,) bool array."""
    m = np.concatenate([[False], np.asarray(missing, dtype=bool), [False]])
    d = np.diff(m.astype(np.int8))
    starts = np.flatnonzero(d == 1)
    stops = np.flatnonzero(d == -1)
    return list(zip(starts.tolist(), stops.tolist()))


def runs_per_column(mask: np.ndarray) -> list[list[tuple[int, int]]]:
    """``find_gaps`` of every column of a (T, M) bool array at once: M lists of runs."""
    T, M = mask.shape
    pad = np.zeros((T + 2, M), dtype=np.int8)
    pad[1:-1] = mask
    d = np.diff(pad, axis=0)
    markers, starts = np.nonzero(d.T == 1)  # marker by marker, in time order
    _, stops = np.nonzero(d.T == -1)
    out: list[list[tuple[int, int]]] = [[] for _ in range(M)]
    for m, a, b in zip(markers.tolist(), starts.tolist(), stops.tolist()):
        out[m].append((a, b))
    return out


def interior(gap: Segment, n: int) -> bool:
    """A gap with valid frames on both sides (not touching the clip's start or end)."""
    return gap[0] > 0 and gap[1] < n


def linear_predict(P: np.ndarray, i: int, seg: Segment) -> np.ndarray:
    """(L, 3) straight line between the frames just before and just after the segment."""
    s, e = seg
    w = ((np.arange(s, e) - (s - 1)) / (e - (s - 1)))[:, None]
    return P[s - 1, i] * (1 - w) + P[e, i] * w


# --- spline ---------------------------------------------------------------------------------
def spline_context(valid: np.ndarray, gap: Segment, min_each_side: int) -> np.ndarray | None:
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


def spline_predict(
    P: np.ndarray, i: int, seg: Segment, valid: np.ndarray, min_each_side: int, kind: str = "gcv"
) -> np.ndarray | None:
    """(L, 3) spline through the context of one segment of marker ``i``, or None (thin context).

    ``valid`` (T,) says which frames of the marker may seed it (the caller removes a trial cut
    from it). ``kind`` ``"gcv"``: a cubic smoothing spline whose smoothing is chosen by
    generalised cross-validation (``scipy.interpolate.make_smoothing_spline``), the idea of
    Woltring's GCVSPL that Nexus uses (there quintic); it does not chase the measurement noise
    of the context. ``"quintic"``: the interpolating quintic through the context.
    """
    s, e = seg
    if not interior(seg, P.shape[0]):
        return None
    ctx = spline_context(valid, seg, min_each_side)
    if ctx is None:
        return None
    if kind == "gcv" and len(ctx) >= 5:
        return _gcv_fill(tuple((ctx - s).tolist()), e - s, P[ctx, i])
    k = int(min(5, len(ctx) - 1))
    k -= 1 - k % 2  # odd degrees keep the not-a-knot interpolation symmetric
    return make_interp_spline(ctx.astype(np.float64), P[ctx, i], k=k)(np.arange(s, e, dtype=np.float64))


# smoothing weights tried by the GCV search (x in frames); the spline's penalty is lam * int f''^2
GCV_LAMBDAS = np.logspace(-4, 5, 28)


@lru_cache(maxsize=4096)
def _smoother(rel_ctx: tuple[int, ...], length: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The natural cubic smoothing spline of a context pattern, for every smoothing weight at once.

    Fitted values are ``(I + lam K)^-1 y`` with the roughness matrix ``K = Q R^-1 Q^T`` of the
    knots (Green and Silverman's formulation, the spline of ``make_smoothing_spline``); with
    ``K = U diag(k) U^T`` every weight costs a rescaling. Returns U (n, n), k (n,) and the
    natural cubic interpolation matrix S (L, n) from knot values to the gap's frames. Gaps of
    the same shape (most of them) share it.
    """
    x = np.asarray(rel_ctx, dtype=np.float64)
    n = len(x)
    h = np.diff(x)
    Q = np.zeros((n, n - 2))
    j = np.arange(n - 2)
    Q[j, j], Q[j + 1, j], Q[j + 2, j] = 1 / h[:-1], -1 / h[:-1] - 1 / h[1:], 1 / h[1:]
    R = np.diag((h[:-1] + h[1:]) / 3) + np.diag(h[1:-1] / 6, 1) + np.diag(h[1:-1] / 6, -1)
    k, U = np.linalg.eigh(Q @ np.linalg.solve(R, Q.T))
    S = CubicSpline(x, np.eye(n), bc_type="natural")(np.arange(length, dtype=np.float64))
    return U, np.maximum(k, 0.0), S


def _gcv_fill(rel_ctx: tuple[int, ...], length: int, y: np.ndarray) -> np.ndarray:
    """(L, 3) the gap from the GCV-best smoothing spline of the context samples y (n, 3)."""
    U, k, S = _smoother(rel_ctx, length)
    n = len(rel_ctx)
    z2 = np.sum((U.T @ y) ** 2, axis=1)  # (n,) energy of the data along each eigenvector
    lk = GCV_LAMBDAS[:, None] * k[None]  # (L, n)
    keep = 1.0 / (1.0 + lk)
    rss = ((1.0 - keep) ** 2) @ z2
    gcv = n * rss / np.maximum(n - keep.sum(axis=1), 1e-9) ** 2
    fitted = U @ (keep[int(np.argmin(gcv))][:, None] * (U.T @ y))
    return S @ fitted


# --- pattern fill from a donor -------------------------------------------------------------
def pattern_predict(P: np.ndarray, i: int, donor: int, seg: Segment) -> np.ndarray:
    """Nexus's pattern fill: the target's linear interpolation plus the donor's deviation from
    its own linear interpolation, ``F(t) = V_F(t) - V_D(t) + D(t)``. The caller makes sure the
    donor is valid over the segment and both are valid at its two ends."""
    s, e = seg
    return linear_predict(P, i, seg) - linear_predict(P, donor, seg) + P[s:e, donor]


# --- rigid-body fill (Kabsch) --------------------------------------------------------------
def kabsch(
    A: np.ndarray, B: np.ndarray, w: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rotations R (L, 3, 3) and centroids so that ``B ≈ R (A - a) + b`` for point sets (L, K, 3).

    ``A`` may be (K, 3) (one reference for every frame); ``w`` (K,) weights the points (a donor
    known to be more rigid counts more). Proper rotations only (det +1).
    """
    A = np.broadcast_to(A, B.shape)
    w = np.full(B.shape[-2], 1.0 / B.shape[-2]) if w is None else np.asarray(w, dtype=np.float64) / np.sum(w)
    a, b = np.einsum("k,lki->li", w, A), np.einsum("k,lki->li", w, B)
    H = np.einsum("k,lki,lkj->lij", w, A - a[:, None], B - b[:, None])
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(_det3(U @ Vt))
    Vt[:, 2] *= d[:, None]  # reflections flipped to the nearest rotation
    R = np.swapaxes(U @ Vt, -1, -2)
    return R, a, b


def _det3(M: np.ndarray) -> np.ndarray:
    """Determinants of (L, 3, 3) matrices (np.linalg.det's LU costs more for so small ones)."""
    return (
        M[:, 0, 0] * (M[:, 1, 1] * M[:, 2, 2] - M[:, 1, 2] * M[:, 2, 1])
        - M[:, 0, 1] * (M[:, 1, 0] * M[:, 2, 2] - M[:, 1, 2] * M[:, 2, 0])
        + M[:, 0, 2] * (M[:, 1, 0] * M[:, 2, 1] - M[:, 1, 1] * M[:, 2, 0])
    )


def rigid_predict(
    P: np.ndarray, i: int, donors: list[int], weights: np.ndarray, segments: list[Segment], every: list[int] | None = None
) -> list[np.ndarray]:
    """(L, 3) per segment: marker ``i`` carried as a rigid part of ``donors`` (valid over it);
    with ``every`` (one step per segment), only the frames ``start::step`` of each.

    The target's place among the donors is taken at the frame just before each segment and at
    the one just after (where target and donors are valid; a segment at the clip's start or end
    has one) and carried through it by the weighted Kabsch rotation of the donors; with both,
    the two predictions are blended linearly across the segment, so the fill meets the data at
    both ends and a slow drift of the target against its donors (skin, a joint) is shared out.
    All segments go through one batched rotation fit.
    """
    T = P.shape[0]
    frames, pre, blend, ends = [], [], [], []
    for (s, e), step in zip(segments, every or [1] * len(segments)):
        refs = [r for r in (s - 1, e) if 0 <= r < T]
        t = np.arange(s, e, step)
        frames.append(t)
        pre.append(np.full(len(t), refs[0]))
        blend.append((t - (s - 1)) / (e - (s - 1)) if len(refs) == 2 else np.zeros(len(t)))
        ends.append(refs)
    # one fit per frame, from the donors at the segment's first reference; one more per
    # segment for its second reference: the target's place there, seen from the first, is
    # R^T (p - b) (exact for rigid donors, half the fits of fitting from both ends)
    f, r0, w = (np.concatenate(x) for x in (frames, pre, blend))
    first = np.array([r[0] for r in ends])
    second = np.array([r[-1] for r in ends])
    R, a, b = kabsch(P[np.concatenate([r0, first])][:, donors], P[np.concatenate([f, second])][:, donors], weights)
    n = len(f)
    local0 = P[first, i] - a[n:]  # the target at the first reference, about the donors' centre
    local1 = np.einsum("lji,lj->li", R[n:], P[second, i] - b[n:])  # at the second, in the first's axes
    seg_of = np.repeat(np.arange(len(segments)), [len(t) for t in frames])
    local = (1.0 - w)[:, None] * local0[seg_of] + w[:, None] * local1[seg_of]
    out = np.einsum("lij,lj->li", R[:n], local) + b[:n]
    out_segs, k = [], 0
    for t in frames:
        out_segs.append(out[k : k + len(t)])
        k += len(t)
    return out_segs


def spread_rank(rank_frames: np.ndarray, P: np.ndarray, i: int, candidates: np.ndarray) -> np.ndarray:
    """(C,) how much each candidate's distance to marker ``i`` varies over ``rank_frames``
    (standard deviation, metres; inf where they are seen together in fewer than 5 frames)."""
    diff = P[rank_frames[:, None], candidates] - P[rank_frames, i][:, None]  # (F, C, 3)
    d = np.sqrt(np.einsum("fck,fck->fc", diff, diff))
    ok = ~np.isnan(d)
    n = ok.sum(axis=0)
    d = np.where(ok, d, 0.0)
    mean = d.sum(axis=0) / np.maximum(n, 1)
    var = (np.where(ok, d - mean, 0.0) ** 2).sum(axis=0) / np.maximum(n - 1, 1)
    return np.where(n >= 5, np.sqrt(var), np.inf)


def spread_matrix(rank_frames: np.ndarray, P: np.ndarray, chunk_elems: int = 1 << 21) -> np.ndarray:
    """(M, M) :func:`spread_rank` of every marker against every other at once (0 on the diagonal).

    Squared distances come from one batched product per frame (|a|² + |b|² - 2 a·b, exact
    enough in float64 for markers metres from the origin and spreads of tenths of a
    millimetre), and the variance from their sums, accumulated over chunks of frames so that
    no temporary holds more than about ``chunk_elems`` numbers."""
    M = P.shape[1]
    n = np.zeros((M, M))
    s1 = np.zeros((M, M))
    s2 = np.zeros((M, M))
    step = max(1, chunk_elems // max(M * M, 1))
    for k in range(0, len(rank_frames), step):
        X = P[rank_frames[k : k + step]]  # (F, M, 3)
        ok = ~np.isnan(X[..., 0])
        X = np.where(ok[..., None], X, 0.0)
        sq = np.einsum("fmk,fmk->fm", X, X)
        D2 = np.maximum(sq[:, :, None] + sq[:, None, :] - 2.0 * (X @ X.transpose(0, 2, 1)), 0.0)
        both = ok[:, :, None] & ok[:, None, :]
        D2 *= both
        n += both.sum(axis=0)
        s1 += np.sqrt(D2).sum(axis=0)
        s2 += D2.sum(axis=0)
    var = np.maximum(s2 - s1 * s1 / np.maximum(n, 1), 0.0) / np.maximum(n - 1, 1)
    out = np.where(n >= 5, np.sqrt(var), np.inf)
    np.fill_diagonal(out, np.where(np.diag(n) >= 5, 0.0, np.inf))  # rounding noise, not spread
    return out


def non_collinear(points: np.ndarray, min_spread_m: float = 0.01) -> bool:
    """Whether (K, 3) points fix a rotation: they do not lie (nearly) on one line."""
    c = points - points.mean(axis=0)
    return len(points) >= 3 and float(np.linalg.svd(c, compute_uv=False)[1]) > min_spread_m


# --- two markers ---------------------------------------------------------------------------
def _turn(u_from: np.ndarray, u_to: np.ndarray, v: np.ndarray) -> np.ndarray:
    """v (L, 3) or (3,) turned by the smallest rotation taking unit u_from to unit u_to (L, 3)."""
    axis = np.cross(u_from, u_to)
    sin = np.linalg.norm(axis, axis=-1, keepdims=True)
    cos = np.sum(u_from * u_to, axis=-1, keepdims=True)
    k = np.where(sin > 1e-12, axis / np.maximum(sin, 1e-12), 0.0)
    return _rotate(v, k, cos, sin)


def _rotate(v: np.ndarray, k: np.ndarray, cos: np.ndarray, sin: np.ndarray) -> np.ndarray:
    """Rodrigues: v rotated about unit axes k by the angles of (cos, sin), each (L, 1)."""
    return v * cos + np.cross(k, v) * sin + k * np.sum(k * v, axis=-1, keepdims=True) * (1 - cos)


def two_marker_predict(P: np.ndarray, i: int, pair: tuple[int, int], seg: Segment, max_offset: float) -> np.ndarray | None:
    """(L, 3) marker ``i`` carried by the two markers ``pair`` (valid over the segment), or None.

    Two markers fix a segment but for its roll about their line. The target is carried by the
    smallest rotation turning their line from the frame before the segment to each frame. Where
    the target is also recorded just after the segment, the roll it shows there (and any change
    of its place along and away from the line) is shared out linearly across the segment, so
    the fill meets the data at both ends: this is a fill of a three-marker segment with one
    marker hidden. With one end only, the roll is unknown: the fill is then used only for
    targets within ``max_offset`` of the line (a blade's markers lie along it), where the roll
    moves them little.
    """
    s, e = seg
    a, b = pair
    refs = [r for r in (s - 1, e) if 0 <= r < P.shape[0] and not np.isnan(P[r, [i, a, b], 0]).any()]
    if not refs:
        return None
    r = refs[0]
    u_r = P[r, b] - P[r, a]
    length = np.linalg.norm(u_r)
    if length < 1e-6:
        return None
    u_r /= length
    off = P[r, i] - P[r, a]
    both = len(refs) == 2
    if not both and np.linalg.norm(off - (off @ u_r) * u_r) > max_offset:
        return None
    u = P[s:e, b] - P[s:e, a]
    u /= np.maximum(np.linalg.norm(u, axis=-1, keepdims=True), 1e-12)
    carried = _turn(u_r[None], u, off[None])
    if not both:
        return P[s:e, a] + carried
    # at the far end: the roll about the line that the carried offset misses, and the rest
    r1 = refs[1]
    u1 = P[r1, b] - P[r1, a]
    u1 /= max(np.linalg.norm(u1), 1e-12)
    c1 = _turn(u_r, u1, off)
    want = P[r1, i] - P[r1, a]
    perp_c, perp_w = c1 - (c1 @ u1) * u1, want - (want @ u1) * u1
    if np.linalg.norm(perp_c) < 1e-6 or np.linalg.norm(perp_w) < 1e-6:
        phi = 0.0
    else:
        phi = float(np.arctan2(np.cross(perp_c, perp_w) @ u1, perp_c @ perp_w))
    rest = want - _rotate(c1[None], u1[None], np.cos([[phi]]), np.sin([[phi]]))[0]
    w = ((np.arange(s, e) - r) / (r1 - r))[:, None]
    rolled = _rotate(carried, u, np.cos(w * phi), np.sin(w * phi))
    return P[s:e, a] + rolled + w * rest


# --- low-rank: a regression on the markers around ----------------------------------------------
def low_rank_predict(
    P: np.ndarray, i: int, donors: list[int], seg: Segment, valid_i: np.ndarray, half_window: int, alpha: float
) -> tuple[np.ndarray, int] | None:
    """(prediction (L, 3), training frames) of marker ``i`` over the segment by a ridge regression
    on ``donors`` (valid over it), or None.

    Around the segment (``half_window`` frames each side), the frames where the marker and every
    donor are valid teach a linear map from the donors' positions to the marker's, both about the
    donors' centroid in each frame (so the walk of the whole body is not learnt): a low-rank
    model of how the marker moves with the markers around it, whatever segment they are on
    (after Gløersen and Federolf's PCA fill, local in time). The ridge weight ``alpha`` is
    relative to the mean variance of the inputs. The fill is then shifted linearly so that it
    meets the data at both ends of the segment, as the rigid fill does.
    """
    s, e = seg
    T = P.shape[0]
    lo, hi = max(0, s - half_window), min(T, e + half_window)
    X = P[lo:hi][:, donors]  # (F, K, 3)
    c = X.mean(axis=1)
    y = P[lo:hi, i] - c
    Xr = (X - c[:, None]).reshape(hi - lo, -1)
    train = valid_i[lo:hi] & ~np.isnan(Xr).any(axis=1)
    train[s - lo : e - lo] = False
    n = int(train.sum())
    if n < MIN_LOW_RANK_FRAMES or np.isnan(Xr[s - lo : e - lo]).any():
        return None
    mx, my = Xr[train].mean(axis=0), y[train].mean(axis=0)
    A = Xr[train] - mx
    sd = A.std(axis=0) + 1e-9
    A /= sd
    G = A.T @ A
    ridge = max(alpha * np.trace(G) / G.shape[0], 1e-9)  # donors that never moved: G is 0, the map 0
    B = np.linalg.solve(G + ridge * np.eye(G.shape[0]), A.T @ (y[train] - my))
    rows = np.arange(s - 1, e + 1)
    rows = rows[(rows >= lo) & (rows < hi)]
    fit = ((Xr[rows - lo] - mx) / sd) @ B + my + c[rows - lo]
    pred = fit[(np.arange(s, e) - rows[0])]
    ends = [(r, fit[r - rows[0]]) for r in (s - 1, e) if lo <= r < hi and valid_i[r] and not np.isnan(fit[r - rows[0]]).any()]
    if len(ends) == 2:
        w = ((np.arange(s, e) - (s - 1)) / (e - (s - 1)))[:, None]
        pred = pred + (1 - w) * (P[ends[0][0], i] - ends[0][1]) + w * (P[ends[1][0], i] - ends[1][1])
    elif ends:
        pred = pred + (P[ends[0][0], i] - ends[0][1])
    return pred, n


def sample_inflation(n: int, p: int) -> float:
    """How much a least-squares fit from ``n`` samples of ``p`` inputs inflates the squared
    prediction error (1 + p / (n - p)): a trial cut, taken out of the training frames, has fewer
    of them than the gap's own fit, and its error is scaled back by the ratio."""
    return 1.0 + p / max(n - p, 1)
