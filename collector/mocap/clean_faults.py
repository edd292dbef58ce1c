"""Fault detection in marker trajectories: spikes, marker clusters and label swaps.

Glossary: ``P`` positions (T, M, 3) in metres, NaN where missing; ``rate`` in Hz; a cluster is
a list of marker indices that move as one rigid body (the markers of one segment).
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.spatial.distance import squareform


# --- spikes ---------------------------------------------------------------------------------
def _trend_weights(offsets: tuple[int, ...]) -> np.ndarray:
    """Weights predicting x[t] from x[t + k] (k in offsets) by a least-squares quadratic."""
    k = np.asarray(offsets, dtype=np.float64)
    X = np.column_stack([np.ones_like(k), k, k * k])
    return np.linalg.pinv(X)[0]


_WIDE = (-3, -2, 2, 3)  # skipping the next neighbours: a two- or three-frame spike does not bend it
_NARROW = (-2, -1, 1, 2)


def _shifted(X: np.ndarray, k: int) -> np.ndarray:
    out = np.full_like(X, np.nan)
    if k > 0:
        out[:-k] = X[k:]
    else:
        out[-k:] = X[: X.shape[0] + k]
    return out


def _trend(X: np.ndarray, offsets: tuple[int, ...]) -> np.ndarray:
    w = _trend_weights(offsets)
    return sum(wi * _shifted(X, k) for wi, k in zip(w, offsets))


def find_spikes(
    P: np.ndarray, rate: float, max_speed: float, max_accel: float, max_iter: int = 4
) -> dict[int, list[int]]:
    """Samples whose acceleration or speed is implausible, per marker: {marker: [frames]}.

    Acceleration: a sample is compared with the quadratic trend of the frames two and three
    before and after it (one and two near a gap); skipping its next neighbours keeps a spike
    of two or three frames from bending its own trend. Leaving that trend by ``d`` takes a
    second difference of ``2 d rate^2``, the acceleration of a one-frame excursion; above
    ``max_accel`` the sample is a suspect, and it is a spike when it also leaves the median of
    its 7-frame window (detrended by the line through the window's ends) by as much, which
    spares the neighbours whose trend it bends. Speed: both one-frame speeds above
    ``max_speed`` in opposite directions (out and back), or, beside a gap, the one speed to
    the one neighbour. Found samples are removed and the search repeats (``max_iter`` times).
    """
    X = P.copy()
    out: dict[int, list[int]] = {}
    T, M = X.shape[:2]
    if T < 3:
        return out
    for _ in range(max_iter):
        valid = ~np.isnan(X[..., 0])
        pred = _trend(X, _WIDE)
        near = _trend(X, _NARROW)
        pred = np.where(np.isnan(pred), near, pred)
        dev = np.linalg.norm(X - pred, axis=-1)
        acc = np.nan_to_num(2.0 * dev * rate * rate, nan=0.0)
        by_acc = acc > max_accel
        if by_acc.any():
            # which of the suspects left the trend themselves, and which were bent by one:
            # a spike also leaves the median of its 7-frame window (robust to 3 bad frames),
            ts, ms = np.nonzero(by_acc)
            win = np.arange(-3, 4)
            rows = np.clip(ts[:, None] + win[None], 0, T - 1)
            w = X[rows, ms[:, None]]  # (n, 7, 3)
            w[(ts[:, None] + win[None] < 0) | (ts[:, None] + win[None] >= T)] = np.nan
            # detrended by the line through the window's ends, so fast steady motion does not
            # bias the median (it would by a frame's travel)
            line = w[:, :1] + (w[:, 6:] - w[:, :1]) * (np.arange(7) / 6.0)[None, :, None]
            ends_suspect = by_acc[np.clip(ts - 3, 0, T - 1), ms] | by_acc[np.clip(ts + 3, 0, T - 1), ms]
            line[ends_suspect] = 0.0  # a suspect at an end would bend the line: plain median there
            line = np.where(np.isnan(line), 0.0, line)
            r = w - line
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                med = np.nanmedian(r, axis=1)
            hampel = 2.0 * np.linalg.norm(r[:, 3] - med, axis=-1) * rate * rate
            by_acc[ts, ms] = np.nan_to_num(hampel, nan=0.0) > max_accel
        v = (X[1:] - X[:-1]) * rate  # velocity from t to t+1
        sp = np.nan_to_num(np.linalg.norm(v, axis=-1), nan=0.0)
        sp_in = np.vstack([np.zeros((1, M)), sp])
        sp_out = np.vstack([sp, np.zeros((1, M))])
        dot = np.zeros((T, M))
        dot[1:-1] = np.nan_to_num(np.einsum("tmi,tmi->tm", v[:-1], v[1:]), nan=0.0)
        by_speed = (sp_in > max_speed) & (sp_out > max_speed) & (dot < 0)
        prev_missing = np.vstack([np.ones((1, M), bool), ~valid[:-1]])
        next_missing = np.vstack([~valid[1:], np.ones((1, M), bool)])
        edge = (prev_missing & ~next_missing & (sp_out > max_speed)) | (
            next_missing & ~prev_missing & (sp_in > max_speed)
        )
        found = valid & (by_acc | by_speed | edge)
        if not found.any():
            break
        t_idx, m_idx = np.nonzero(found)
        for t, m in zip(t_idx.tolist(), m_idx.tolist()):
            out.setdefault(m, []).append(t)
        X[found] = np.nan
    return {m: sorted(v) for m, v in out.items()}


# --- clusters -------------------------------------------------------------------------------
def pair_distances(P: np.ndarray) -> np.ndarray:
    """(T, M, M) distances between every pair of markers (NaN where either is missing)."""
    d = P[:, :, None, :] - P[:, None, :, :]
    return np.sqrt(np.einsum("tijk,tijk->tij", d, d))


def pair_spreads(
    P: np.ndarray, max_size_m: float = 1.3, max_frames: int = 250, min_frames: int = 10, share: float = 0.9
) -> np.ndarray:
    """(M, M) robust spread of each pair's distance, metres (1000 where the pair cannot be
    partners: seen together too rarely or too far apart). See :func:`find_clusters`."""
    step = -(-P.shape[0] // max_frames)  # at most max_frames frames, spread over the take
    D = pair_distances(P[::step])
    both = ~np.isnan(D)
    med, n_both = _median0(D)
    n_b = np.maximum(n_both, 1)
    dev = np.sort(np.where(both, np.abs(D - np.nan_to_num(med)[None]), np.inf), axis=0)
    spread = np.take_along_axis(dev, np.floor(share * (n_b - 1)).astype(int)[None], axis=0)[0]
    ok = (n_both >= max(min_frames, 0.2 * D.shape[0])) & (np.nan_to_num(med, nan=np.inf) < max_size_m)
    S = np.where(ok, np.nan_to_num(spread, nan=1e3), 1e3)
    S = np.maximum(S, S.T)
    np.fill_diagonal(S, 0.0)
    return S


def find_clusters(
    P: np.ndarray,
    tolerance: float,
    max_size_m: float = 1.3,
    max_frames: int = 250,
    min_frames: int = 10,
    share: float = 0.9,
) -> list[list[int]]:
    """Groups of markers whose pairwise distances stay constant (within ``tolerance``).

    The spread of a pair is how far its distance strays from its median in ``share`` of the
    frames where both are seen (a robust measure: swaps and spikes in the other frames do not
    count). Pairs seen together in fewer than a fifth of the frames (or ``min_frames``), or further
    apart than ``max_size_m``, are not partners. Clusters come from complete-linkage
    clustering of the spreads cut at ``tolerance``, so every pair inside a cluster is rigid
    (no chaining across joints); single markers are left out. Long clips are subsampled.
    """
    T, M = P.shape[:2]
    if M < 2 or T < 2:
        return []
    S = pair_spreads(P, max_size_m, max_frames, min_frames, share)
    Z = linkage(squareform(S, checks=False), method="complete")
    labels = fcluster(Z, t=tolerance, criterion="distance")
    clusters = [sorted(np.flatnonzero(labels == k).tolist()) for k in np.unique(labels)]
    clusters = [c for c in clusters if len(c) >= 2]
    return sorted(clusters, key=lambda c: c[0])


# --- label swaps -----------------------------------------------------------------------------
def _reference(P: np.ndarray, cluster: list[int], max_frames: int = 3000) -> np.ndarray:
    step = -(-P.shape[0] // max_frames)
    return _median0(pair_distances(P[::step][:, cluster]))[0]


def _median0(D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Median along axis 0 ignoring NaN (NaN where nothing is left) and the count of values,
    without numpy's slow masked-array path: missing values sort last as inf."""
    ok = ~np.isnan(D)
    n = ok.sum(axis=0)
    Ds = np.sort(np.where(ok, D, np.inf), axis=0)
    med = np.take_along_axis(Ds, ((np.maximum(n, 1) - 1) // 2)[None], axis=0)[0]
    return np.where(n > 0, med, np.nan), n


def _covered_by(V: np.ndarray, members: list[int]) -> bool:
    """Every violated pair of the (k, k) matrix V involves one of ``members``."""
    W = V.copy()
    W[members, :] = False
    W[:, members] = False
    return not W.any()


def _fits(frame: np.ndarray, cluster: list[int], ref: np.ndarray, tolerance: float) -> bool:
    q = frame[cluster]
    d = np.linalg.norm(q[:, None] - q[None], axis=-1)
    return not bool(np.nan_to_num(np.abs(d - ref) > tolerance, nan=False).any())


def _exchanged(frame: np.ndarray, i: int, j: int) -> np.ndarray:
    """A copy of one frame's (M, 3) positions with markers ``i`` and ``j`` exchanged."""
    out = frame.copy()
    out[[i, j]] = frame[[j, i]]
    return out


def _fits_swapped(P, t, i, j, clusters, refs, owner, tolerance) -> bool:
    frame = _exchanged(P[t], i, j)
    return all(_fits(frame, clusters[ci], refs[ci], tolerance) for ci in {owner[i], owner[j]})


def find_swaps(
    P: np.ndarray, clusters: list[list[int]], tolerance: float, min_frames: int = 1, max_bridge: int = 10
) -> list[dict]:
    """Label swaps: runs of frames where exchanging two markers restores their clusters' shape.

    Only clusters of three or more markers can be judged. In a frame where some rigid distance
    of a cluster is off by more than ``tolerance``: if every broken distance involves one of two
    members and exchanging those two makes the whole cluster fit, they are swapped; if a
    cluster's broken distances all involve one member, and another cluster has such a member in
    the same frame, and exchanging the two makes both clusters fit, those are swapped (a swap
    between segments, such as the two wrists). Returns ``[{"a": i, "b": j, "start": t0,
    "stop": t1}]`` (marker indices, stop exclusive), sorted by start.
    """
    clusters = [c for c in clusters if len(c) >= 3]
    if not clusters:
        return []
    refs = [_reference(P, c) for c in clusters]
    broken = []
    for c, ref in zip(clusters, refs):
        D = pair_distances(P[:, c])
        broken.append(np.nan_to_num(np.abs(D - ref[None]) > tolerance, nan=False))
    frames = np.flatnonzero(np.any([b.any(axis=(1, 2)) for b in broken], axis=0))
    swapped_at: dict[tuple[int, int], list[int]] = {}
    for t in frames.tolist():
        for pair in _swaps_in_frame(P[t], clusters, refs, [b[t] for b in broken], tolerance):
            swapped_at.setdefault(pair, []).append(t)
    owner = {m: ci for ci, c in enumerate(clusters) for m in c}
    out = []
    for (i, j), fr in swapped_at.items():
        f = _bridged(P, i, j, sorted(set(fr)), clusters, refs, owner, tolerance, max_bridge)
        breaks = np.flatnonzero(np.diff(f) > 1)
        starts = np.concatenate([[0], breaks + 1])
        stops = np.concatenate([breaks + 1, [len(f)]])
        for a, b in zip(starts, stops):
            if b - a >= min_frames:
                out.append({"a": int(i), "b": int(j), "start": int(f[a]), "stop": int(f[b - 1] + 1)})
    return sorted(out, key=lambda s: (s["start"], s["a"]))


def _swaps_in_frame(
    frame: np.ndarray, clusters: list[list[int]], refs: list[np.ndarray], broken: list[np.ndarray], tolerance: float
) -> list[tuple[int, int]]:
    """The swapped pairs (i < j, marker indices) of one frame: within a cluster first, in
    cluster order, then between two clusters whose breaks each one lone member explains.
    ``broken`` holds each cluster's (k, k) broken distances in this frame."""
    pairs: list[tuple[int, int]] = []
    singles: list[tuple[int, int]] = []  # (cluster, marker) that alone explain a cluster's breaks
    for ci, c in enumerate(clusters):
        V = broken[ci]
        if not V.any() or V.sum() // 2 > 2 * len(c) - 3:
            continue  # nothing broken, or more broken than any one swap can break
        pair, single = _swap_within(frame, c, refs[ci], V, tolerance)
        if pair is not None:
            pairs.append(pair)
        elif single is not None:
            singles.append((ci, single))
    for x in range(len(singles)):
        for y in range(x + 1, len(singles)):
            (ci, i), (cj, j) = singles[x], singles[y]
            swapped = _exchanged(frame, i, j)
            if _fits(swapped, clusters[ci], refs[ci], tolerance) and _fits(swapped, clusters[cj], refs[cj], tolerance):
                pairs.append(tuple(sorted((i, j))))
    return pairs


def _swap_within(
    frame: np.ndarray, c: list[int], ref: np.ndarray, V: np.ndarray, tolerance: float
) -> tuple[tuple[int, int] | None, int | None]:
    """One cluster in one frame: the two members (marker indices, sorted) whose exchange
    explains every broken distance ``V`` and makes the cluster fit, else None; and the lone
    member that alone explains the breaks (a candidate for a swap with another cluster), else
    None."""
    involved = np.flatnonzero(V.any(axis=1)).tolist()
    lone = [a for a in involved if _covered_by(V, [a])]
    single = c[lone[0]] if len(lone) == 1 or (len(lone) == 2 and V.sum() // 2 == 1) else None
    for x in range(len(involved)):
        for y in range(x + 1, len(involved)):
            a, b = involved[x], involved[y]
            if _covered_by(V, [a, b]) and _fits(_exchanged(frame, c[a], c[b]), c, ref, tolerance):
                return tuple(sorted((c[a], c[b]))), single
    return None, single


def _bridged(P, i, j, f: list[int], clusters, refs, owner, tolerance, max_bridge: int) -> np.ndarray:
    """The frames ``f`` of one swap with the short stretches between them bridged where the
    swap could not be judged (say the one marker that tells the pair apart was hidden) but
    fits as well swapped as not (at most ``max_bridge`` frames a stretch)."""
    bridged = [f[0]]
    for t in f[1:]:
        gap = range(bridged[-1] + 1, t)
        if 0 < len(gap) <= max_bridge and all(
            _fits_swapped(P, u, i, j, clusters, refs, owner, tolerance) for u in gap
        ):
            bridged.extend(gap)
        bridged.append(t)
    return np.array(bridged)


def apply_swaps(P: np.ndarray, residuals: np.ndarray, swaps: list[dict]) -> None:
    """Exchange the two markers of each swap over its frames (in place)."""
    for s in swaps:
        i, j, a, b = s["a"], s["b"], s["start"], s["stop"]
        P[a:b, [i, j]] = P[a:b, [j, i]]
        residuals[a:b, [i, j]] = residuals[a:b, [j, i]]
