"""Gap filling, one gap at a time: donors chosen per gap, the method chosen by its expected error.

For each gap of each marker the planner finds what could fill it, in this order of preference:

1. ``rigid``: the marker carried by three or more *donors*, the markers valid over the gap whose
   distance to it stayed most constant (around the gap and over the take, whatever their
   segment) and that stayed rigid with each other, by a weighted Kabsch fit blended between the
   two ends of the gap (``clean_gaps.rigid_predict``);
2. ``pattern``: the marker's line across the gap plus the deviation of one correlated donor (the
   one whose velocity matched the marker's best around the gap);
3. ``spline``: a GCV smoothing spline, only for short gaps (``spline_max_gap``);
4. ``two_markers``: carried by the rotation of the line of two donors (markers near that line).

Each candidate's *expected error* is measured on the same marker: stretches of known data near
the gap, as long as the gap, are cut and filled the same way (same donors) and compared with
what was recorded; so is plain linear interpolation. The candidate with the lowest expected
error fills the gap, unless it does no better than linear interpolation would (then the gap is
left open: the fill would be made up, and a mapping interpolates linearly anyway). A gap that
no candidate can fill is left open and reported with the reason; nothing is extrapolated.

Gaps are filled from recorded samples first; gaps still open are tried once more with filled
samples allowed as donors (reported as ``donors_filled``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from collector.mocap.clean_gaps import (
    Segment,
    interior,
    linear_predict,
    low_rank_predict,
    non_collinear,
    pattern_predict,
    rigid_predict,
    runs_per_column,
    sample_inflation,
    spline_context,
    spline_predict,
    spread_matrix,
    spread_rank,
    two_marker_predict,
)

PREFERENCE = ("rigid", "pattern", "spline", "two_markers", "low_rank")
MAX_TRIALS = 4
MIN_TRIAL_FRAMES = 1
TRIAL_SAMPLES = 48  # frames of the trial cuts a rigid fit is scored on
TRUSTED_SPREAD_M = 0.01  # rigid donors whose distance to the marker varies less than this
SURE_ERROR_M = 0.005  # a measured expected error this small fills in the first pass
CLOSE_ENOUGH_M = 0.003  # a fill expected this close is kept even where a line would do as well
ERROR_FLOOR_M = 1e-6  # expected errors below a micrometre weigh as a micrometre
UNKNOWN_ERROR_M = 0.02  # what a fill without a measured error is assumed to be off by, as a donor
MIN_LINE_M = 0.03  # two donors this far apart, at least, fix a line to carry a marker by
PATTERN_MARGIN = 0.7  # a pattern fill must expect under 0.7 x the best other error
MUTUAL_FACTOR, MUTUAL_FLOOR_M = 1.5, 0.003  # rigid donors must be rigid with each other too
MATRIX_MAX_MARKERS = 1024  # above this, whole-take spreads are computed per marker, as asked


@dataclass
class GapFill:
    """What happened to one gap (frames of the source, 0-based, stop exclusive)."""

    marker: int
    start: int
    stop: int
    method: str | None = None
    donors: list[int] = field(default_factory=list)
    expected_error_m: float | None = None
    linear_error_m: float | None = None
    trials: int = 0
    trial_frames: int = 0
    donors_filled: bool = False
    reason: str = ""
    candidates: dict[str, float | None] = field(default_factory=dict)
    blend: tuple[str, float, list[int]] | None = None  # the second fill averaged in: method, weight, donors

    def to_report(self, labels: list[str]) -> dict[str, Any]:
        out: dict[str, Any] = {"start": self.start, "stop": self.stop, "method": self.method}
        if self.donors:
            out["donors"] = [labels[j] for j in self.donors]
        for key in ("expected_error_m", "linear_error_m"):
            v = getattr(self, key)
            out[key] = None if v is None else round(float(v), 6)
        out["trials"] = self.trials
        if self.trials:
            out["trial_frames"] = self.trial_frames
        if self.donors_filled:
            out["donors_filled"] = True
        if self.reason:
            out["reason"] = self.reason
        if self.candidates:
            out["candidates"] = {k: None if v is None else round(float(v), 6) for k, v in self.candidates.items()}
        if self.blend is not None:
            method, weight, donors = self.blend
            out["blend"] = {"method": method, "weight": round(float(weight), 3), "donors": [labels[j] for j in donors]}
        return out


@dataclass
class FillOptions:
    methods: tuple[str, ...]
    rate: float
    spline_max_gap: int = 10
    spline_min_context: int = 5
    spline_kind: str = "gcv"
    rigid_min_markers: int = 3
    rigid_max_donors: int = 6
    rigid_max_gap: int | None = None
    pattern_max_gap: int = 50
    two_markers_max_offset: float = 0.06
    max_size_m: float = 1.3
    clusters: dict[int, list[int]] = field(default_factory=dict)  # marker -> its given cluster
    widen: bool = True  # rigid donors beyond a given cluster when it has too few
    pattern_donors: dict[int, int] = field(default_factory=dict)
    low_rank_donors: int = 8
    low_rank_alpha: float = 0.01


@dataclass
class _Candidate:
    """One way to fill a gap: ``predict(P, i, valid_i, segment)`` gives (L, 3) or None, where
    ``valid_i`` (T,) are the marker's usable frames; ``many(P, i, segments)`` does a batch."""

    method: str
    donors: list[int]
    predict: Callable[[np.ndarray, int, np.ndarray, Segment], np.ndarray | None]
    many: Callable[..., list[np.ndarray]] | None = None  # (P, i, segments, every) -> predictions
    trusted: bool = False  # good enough to use without a measured expected error
    gap_pred: np.ndarray | None = None  # the gap's prediction, when made with the trials
    learns: bool = False  # predict returns (prediction, training frames): a trial's error is scaled
    trial_frames: np.ndarray | None = None  # the trial frames it was scored on, and its residuals there
    trial_resid: np.ndarray | None = None


def fill_gaps(P: np.ndarray, opts: FillOptions) -> list[GapFill]:
    """Fill the gaps of P (T, M, 3) in place; one :class:`GapFill` per gap, in marker order.

    First pass, shortest gaps first: a gap is filled now only when its fill is trustworthy
    (rigid donors that stayed rigid with it, a short spline, or a measured expected error under
    SURE_ERROR_M); the others wait. What is filled lends to the longer gaps after it, counted as
    less rigid by its own expected error (a forearm marker hidden for a second is best carried
    by its segment's other markers, one of which flickered for two frames). Second pass: the
    waiting gaps, surest first, with every filled sample allowed as a donor (a foot marker whose
    two partners were hidden too is better carried by the partners once they are filled than
    by a marker on another segment).
    """
    tk = _Take(P, opts)
    plans = [GapFill(m, s, e) for m, runs in enumerate(runs_per_column(~tk.recorded)) for s, e in runs]
    usable = tk.recorded.copy()
    waiting = []
    for g in sorted(plans, key=lambda g: g.stop - g.start):  # short gaps first: they lend to long ones
        choice = _plan(tk, usable, g)
        if choice is not None and (choice.cand.trusted or (choice.err is not None and choice.err <= SURE_ERROR_M)):
            _apply(tk, g, choice)
            usable[g.start : g.stop, g.marker] = g.method is not None
        elif choice is not None:
            waiting.append((np.inf if choice.err is None else choice.err, len(waiting), g, choice))
    usable = ~np.isnan(P[..., 0])
    for _, _, g, first in sorted(waiting, key=lambda w: w[:2]):  # the surest first: they may lend to the others
        lo, hi = max(g.start - 1, 0), g.stop + 1
        # nothing around the gap was filled since: the first pass's plan stands
        choice = _plan(tk, usable, g) if (usable[lo:hi] & ~tk.recorded[lo:hi]).any() else first
        if choice is not None:
            _apply(tk, g, choice)
            g.donors_filled = bool(choice.cand.donors) and not tk.recorded[g.start : g.stop, choice.cand.donors].all()
        usable[g.start : g.stop, g.marker] = ~np.isnan(P[g.start : g.stop, g.marker, 0])
    return plans


class _Take:
    """What filling one take shares: the positions (filled in place), which samples were
    recorded, each sample's expected error (``doubt``: 0 where recorded) and, per marker, how
    much its distance to every other marker varied over the whole take (computed once)."""

    def __init__(self, P: np.ndarray, opts: FillOptions) -> None:
        self.P, self.opts = P, opts
        self.recorded = ~np.isnan(P[..., 0])
        self.doubt = np.zeros(self.recorded.shape)
        self._spread: np.ndarray | None = None
        self._rows: dict[int, np.ndarray] = {}

    def take_spread(self, m: int) -> np.ndarray:
        """(M,) how much marker m's distance to each marker varied over the recorded take (at most
        400 frames of it): all pairs at once the first time one is asked, or one marker at a
        time for takes with more than MATRIX_MAX_MARKERS markers (the matrix would not fit)."""
        T, M = self.P.shape[:2]
        frames = np.arange(0, T, -(-T // 400))
        if M > MATRIX_MAX_MARKERS:
            if m not in self._rows:
                rec = self.recorded[frames][..., None]
                self._rows[m] = spread_rank(np.arange(len(frames)), np.where(rec, self.P[frames], np.nan), m, np.arange(M))
            return self._rows[m]
        if self._spread is None:
            self._spread = spread_matrix(frames, np.where(self.recorded[..., None], self.P, np.nan))
        return self._spread[m]


@dataclass
class _Choice:
    cand: _Candidate
    err: float | None
    trials: list[Segment]
    blend: tuple[_Candidate, float] | None = None  # (the other candidate, its weight)


def _plan(tk: _Take, usable: np.ndarray, gap: GapFill) -> _Choice | None:
    """The best way to fill one gap, or None (``gap.reason`` says why). Trial cuts are scored
    on recorded samples; ``usable``: the samples a donor may lend."""
    P, truth, opts = tk.P, tk.recorded, tk.opts
    m, seg = gap.marker, (gap.start, gap.stop)
    gap.candidates, gap.reason = {}, ""
    if not truth[:, m].any():
        gap.reason = "no recorded sample of this marker"
        return None
    cands, guide = _candidates(tk, usable, m, seg)
    if not cands:
        gap.reason = _why_open(seg, P.shape[0], opts)
        return None
    trials = _trial_segments(P, truth[:, m], usable, seg, cands, guide)
    gap.trials = len(trials)
    gap.trial_frames = trials[0][1] - trials[0][0] if trials else 0
    gap.linear_error_m = _rmse(P, m, trials, [linear_predict(P, m, t) for t in trials]) if trials else None
    scored = []
    for c in cands:
        err = _expected_error(P, m, truth[:, m], c, trials, seg) if trials else None
        gap.candidates[c.method] = err
        scored.append((err, c))
    choice = _blend(_choose([x for x in scored if x[1].method != "low_rank"] or scored), scored, trials)
    err, best, lin = choice.err, choice.cand, gap.linear_error_m
    if err is not None and lin is not None and err >= max(lin, CLOSE_ENOUGH_M) and interior(seg, P.shape[0]):
        gap.reason = f"no method beats linear interpolation here (best {best.method} {err * 1e3:.1f} mm)"
        return None
    return choice


def _blend(best: tuple[float | None, _Candidate], scored: list[tuple[float | None, _Candidate]], trials) -> _Choice:
    """The best candidate averaged with the low-rank one, each weighted by the inverse square of
    its expected error (their errors are largely independent: one follows the segment, the
    other the markers around); the blend's own expected error comes from its trial residuals."""
    err, cand = best
    other = next(((e, c) for e, c in scored if c.method == "low_rank" and c is not cand), None)
    if err is None or other is None or other[0] is None or cand.trial_frames is None:
        return _Choice(cand, err, trials)
    e2, c2 = other
    a, b = max(err, ERROR_FLOOR_M), max(e2, ERROR_FLOOR_M)  # a perfect trial fit must not divide by zero
    w2 = a**2 / (a**2 + b**2)  # (1/b²) / (1/a² + 1/b²)
    common, i1, i2 = np.intersect1d(cand.trial_frames, c2.trial_frames, return_indices=True)
    if not len(common):
        return _Choice(cand, err, trials)
    mix = (1 - w2) * cand.trial_resid[i1] + w2 * c2.trial_resid[i2]
    blended = float(np.sqrt(np.mean(np.sum(mix**2, axis=-1))))
    if w2 > 0.5:  # the report names the larger part first
        cand, c2, w2 = c2, cand, 1 - w2
    return _Choice(cand, blended, trials, (c2, w2))


def _gap_prediction(P: np.ndarray, gap: GapFill, c: _Candidate) -> np.ndarray | None:
    pred = c.gap_pred
    if pred is None:
        pred = c.predict(P, gap.marker, ~np.isnan(P[:, gap.marker, 0]), (gap.start, gap.stop))
        pred = pred[0] if c.learns and pred is not None else pred
    return None if pred is None or np.isnan(pred).any() else pred


def _apply(tk: _Take, gap: GapFill, choice: _Choice) -> None:
    P, seg = tk.P, (gap.start, gap.stop)
    pred = _gap_prediction(P, gap, choice.cand)
    if pred is not None and choice.blend is not None:
        other, w = choice.blend
        pred2 = _gap_prediction(P, gap, other)
        if pred2 is not None:
            pred = (1 - w) * pred + w * pred2
            gap.blend = (other.method, w, other.donors)
    if pred is None:
        gap.reason = f"{choice.cand.method} fill failed on the gap itself"
        return
    P[seg[0] : seg[1], gap.marker] = pred
    tk.doubt[seg[0] : seg[1], gap.marker] = UNKNOWN_ERROR_M if choice.err is None else choice.err
    gap.method, gap.donors, gap.expected_error_m, gap.reason = choice.cand.method, choice.cand.donors, choice.err, ""


def _choose(scored: list[tuple[float | None, _Candidate]]) -> tuple[float | None, _Candidate]:
    """The candidate with the lowest expected error, a pattern fill only when clearly below the
    rigid one's (PATTERN_MARGIN: it models translation only, so its error grows faster than
    the trial cuts show when the segment turns more in the gap); without estimates, the first
    preferred."""
    known = [(err * (1.0 / PATTERN_MARGIN if c.method == "pattern" else 1.0), i, err, c)
             for i, (err, c) in enumerate(scored) if err is not None]
    if known:
        _, _, err, c = min(known, key=lambda x: (x[0], x[1]))
        return err, c
    return None, scored[0][1]


def _why_open(seg: Segment, T: int, opts: FillOptions) -> str:
    length = seg[1] - seg[0]
    if not interior(seg, T):
        return "at the start or end of the take, with fewer than three donors to carry it"
    if length > opts.spline_max_gap:
        return f"{length} frames and no donors cover it (spline only up to {opts.spline_max_gap})"
    return "no donors cover it and too little recorded context for a spline"


# --- candidates ----------------------------------------------------------------------------
def _context_frames(T: int, seg: Segment, rate: float) -> np.ndarray:
    """Frames around a gap (both sides) that judge which donors move with the marker."""
    s, e = seg
    w = max(2 * (e - s), int(round(0.5 * rate)), 10)
    return np.concatenate([np.arange(max(0, s - w), s), np.arange(e, min(T, e + w))])


def _candidates(tk: _Take, valid: np.ndarray, m: int, seg: Segment) -> tuple[list[_Candidate], int | None]:
    """What could fill the gap, in order of preference, and the marker that moves most like
    this one around it (None when no marker covers the gap)."""
    P, opts = tk.P, tk.opts
    T = P.shape[0]
    s, e = seg
    length = e - s
    ends = [r for r in (s - 1, e) if 0 <= r < T]
    ends_ok = [r for r in ends if valid[r, m]]
    if not ends_ok:
        return [], None
    covers = valid[s:e].all(axis=0) & valid[ends_ok].all(axis=0)
    covers[m] = False
    pool = np.flatnonzero(covers)
    ctx = _context_frames(T, seg, opts.rate)
    spread = np.zeros(0)
    if len(pool):
        # how much each distance varied around the gap and over the whole take: near the gap
        # says what holds now, the take guards against a pair that only kept still there
        spread = np.sqrt((spread_rank(ctx, P, m, pool) ** 2 + tk.take_spread(m)[pool] ** 2) / 2)
        spread = np.hypot(spread, tk.doubt[s:e, pool].max(axis=0, initial=0.0))
    near = np.linalg.norm(P[ends_ok][:, pool] - P[ends_ok, m][:, None], axis=-1).mean(axis=0)  # valid there
    keep = np.isfinite(spread) & (near < opts.max_size_m)
    pool, spread = pool[keep], spread[keep]
    order = np.argsort(spread, kind="stable")
    pool, spread = pool[order], spread[order]
    out: list[_Candidate] = []
    has_both = interior(seg, T)
    for method in sorted(opts.methods, key=PREFERENCE.index):
        if method == "rigid" and (opts.rigid_max_gap is None or length <= opts.rigid_max_gap):
            c = _rigid_candidate(tk, m, ends_ok[0], pool, spread)
        elif method == "pattern" and has_both and length <= opts.pattern_max_gap and len(pool):
            c = _pattern_candidate(P, m, ctx, pool, opts)
        elif method == "spline" and has_both and length <= opts.spline_max_gap:
            c = _Candidate("spline", [], _spline(opts), trusted=True)
            if spline_context(valid[:, m], seg, opts.spline_min_context) is None:
                c = None
        elif method == "two_markers" and len(pool) >= 2 and not any(c.method == "rigid" and c.trusted for c in out):
            c = _two_marker_candidate(P, m, seg, pool, opts)
        elif method == "low_rank" and has_both:
            c = _low_rank_candidate(tk, m, seg)
        else:
            c = None
        if c is not None:
            out.append(c)
    return out, (int(pool[0]) if len(pool) else None)


def _mutually_rigid(tk: _Take, pool: np.ndarray, spread: np.ndarray, want: int) -> np.ndarray:
    """Indices into ``pool`` (ordered by rigidity with the marker) of donors that are also rigid
    with each other over the take (their distances vary no more than MUTUAL_FACTOR times the
    candidate's own to the marker, or MUTUAL_FLOOR_M): carried together they act as one body,
    not as pieces of two segments pulling the fit apart."""
    chosen = [0]
    for k in range(1, len(pool)):
        lim = max(MUTUAL_FACTOR * spread[k], MUTUAL_FLOOR_M)
        if all(tk.take_spread(int(pool[k]))[int(pool[c])] <= lim for c in chosen):
            chosen.append(k)
        if len(chosen) == want:
            break
    return np.array(chosen)


def _rigid_candidate(tk: _Take, m: int, ref: int, pool: np.ndarray, spread: np.ndarray) -> _Candidate | None:
    P, opts = tk.P, tk.opts
    given = opts.clusters.get(m)
    if given is not None:
        inside = np.isin(pool, given)
        if inside.sum() >= opts.rigid_min_markers or not opts.widen:
            pool, spread = pool[inside], spread[inside]
    if len(pool) < opts.rigid_min_markers:
        return None
    keep = _mutually_rigid(tk, pool, spread, opts.rigid_max_donors)
    if len(keep) >= opts.rigid_min_markers:
        pool, spread = pool[keep], spread[keep]
    # the most rigid few, and more of nearly the same rigidity (up to rigid_max_donors)
    k = opts.rigid_min_markers
    limit = 1.5 * spread[k - 1] + 1e-4
    n = int(min(opts.rigid_max_donors, max(k, np.sum(spread <= limit))))
    while n <= len(pool) and not non_collinear(P[ref, pool[:n]]):
        n += 1
    if n > len(pool):
        return None
    donors = pool[:n].tolist()
    weights = 1.0 / (spread[:n] + 5e-4) ** 2

    def many(P_, i, segs, every=None):
        return rigid_predict(P_, i, donors, weights, segs, every)

    trusted = bool(spread[k - 1] <= TRUSTED_SPREAD_M)
    return _Candidate("rigid", donors, lambda P_, i, valid_i, seg: many(P_, i, [seg])[0], many, trusted)


def _pattern_candidate(P, m, ctx, pool, opts: FillOptions) -> _Candidate | None:
    if m in opts.pattern_donors:
        d = opts.pattern_donors[m]
        if d not in pool:
            return None
    else:
        # the donor whose frame-to-frame motion matched the marker's best around the gap
        f = ctx[:-1][np.diff(ctx) == 1]
        idx = np.append(pool, m)
        v = P[(f + 1)[:, None], idx] - P[f[:, None], idx]
        dv = v[:, :-1] - v[:, -1:]
        sq = np.einsum("fck,fck->fc", dv, dv)
        ok = ~np.isnan(sq)
        n = ok.sum(axis=0)
        score = np.where(n >= 5, np.where(ok, sq, 0.0).sum(axis=0) / np.maximum(n, 1), np.inf)
        if not np.isfinite(score).any():
            return None
        d = int(pool[int(np.argmin(score))])
    return _Candidate("pattern", [d], lambda P_, i, valid_i, seg: pattern_predict(P_, i, d, seg))


def _spline(opts: FillOptions):
    def predict(P_, i, valid_i, seg):
        return spline_predict(P_, i, seg, valid_i, opts.spline_min_context, opts.spline_kind)

    return predict


def _two_marker_candidate(P, m, seg, pool, opts: FillOptions) -> _Candidate | None:
    """The two most rigid donors (the target's segment partners, when it has three markers),
    or the most rigid and the third when the first two are too close to fix a line."""
    ref = seg[0] - 1 if seg[0] > 0 else seg[1]
    pairs = [(int(pool[0]), int(b)) for b in pool[1:3]]
    pairs = [ab for ab in pairs if np.linalg.norm(P[ref, ab[0]] - P[ref, ab[1]]) > MIN_LINE_M]
    if not pairs:
        return None
    pair = pairs[0]
    if two_marker_predict(P, m, pair, seg, opts.two_markers_max_offset) is None:
        return None
    return _Candidate(
        "two_markers", list(pair), lambda P_, i, valid_i, s_: two_marker_predict(P_, i, pair, s_, opts.two_markers_max_offset)
    )


def _low_rank_candidate(tk: _Take, m: int, seg: Segment) -> _Candidate | None:
    """A regression on the ``low_rank_donors`` markers whose distance to this one varied least
    over the take, among those valid all around the gap (``clean_gaps.low_rank_predict``)."""
    P, opts = tk.P, tk.opts
    half = _low_rank_window(seg, opts.rate)
    lo, hi = max(0, seg[0] - half), min(P.shape[0], seg[1] + half)
    around = ~np.isnan(P[lo:hi, :, 0]).any(axis=0)
    around[m] = False
    order = np.argsort(tk.take_spread(m), kind="stable")
    donors = [int(j) for j in order if around[j]][: opts.low_rank_donors]
    if len(donors) < 3:
        return None

    def predict(P_, i, valid_i, s_):
        return low_rank_predict(P_, i, donors, s_, valid_i, _low_rank_window(s_, opts.rate), opts.low_rank_alpha)

    return _Candidate("low_rank", donors, predict, learns=True)


def _low_rank_window(seg: Segment, rate: float) -> int:
    """Frames each side of a gap that a low-rank fit learns from: three gap lengths, at least a second."""
    return max(3 * (seg[1] - seg[0]), int(round(rate)))


# --- expected errors -----------------------------------------------------------------------
def _trial_segments(
    P: np.ndarray, truth_i: np.ndarray, usable: np.ndarray, seg: Segment, cands: list[_Candidate], guide: int | None
) -> list[Segment]:
    """Up to MAX_TRIALS stretches as long as the gap where the marker was recorded and every
    candidate's donors are usable (with a frame on each side), not overlapping each other.

    A fill's error grows with how much the segment moves across the gap, so the stretches
    chosen are those where ``guide`` (the marker that moves most like this one; recorded through
    the gap) bent away from a straight line about as much as it does across the gap itself,
    the nearest first among equals. Where the take is too short for stretches as long as the
    gap, shorter ones (half, a quarter, ...) down to MIN_TRIAL_FRAMES."""
    s, e = seg
    T = len(truth_i)
    need = sorted({j for c in cands if not c.learns for j in c.donors})  # a learnt fit skips a trial it cannot make
    ok = truth_i & usable[:, need].all(axis=1) if need else truth_i.copy()
    csum = np.concatenate([[0], np.cumsum(ok)])
    length = e - s
    while length >= MIN_TRIAL_FRAMES:
        win = length + 2
        starts = np.flatnonzero(csum[win:] - csum[:-win] == win) + 1 if T >= win else np.zeros(0, int)
        if len(starts):
            rank = np.abs(starts - s) / T
            if guide is not None and interior(seg, T):
                bend = _bend(P[:, guide], starts, length) + 1e-4
                rank = rank + np.abs(np.log(bend / (_bend(P[:, guide], np.array([s]), length)[0] + 1e-4)))
            taken: list[int] = []
            for c in starts[np.argsort(rank, kind="stable")].tolist():
                if all(abs(c - t) >= length for t in taken):
                    taken.append(c)
                    if len(taken) == MAX_TRIALS:
                        break
            return [(c, c + length) for c in taken]
        length //= 2
    return []


def _bend(x: np.ndarray, starts: np.ndarray, length: int) -> np.ndarray:
    """(S,) RMS distance of a trajectory x (T, 3) from the chord across each [c, c+length)."""
    idx = starts[:, None] + np.arange(length)[None]
    w = ((np.arange(length) + 1) / (length + 1))[None, :, None]
    chord = x[starts - 1][:, None] * (1 - w) + x[starts + length][:, None] * w
    return np.sqrt(np.mean(np.sum((x[idx] - chord) ** 2, axis=-1), axis=1))


def _expected_error(
    P: np.ndarray, m: int, truth_i: np.ndarray, c: _Candidate, trials: list[Segment], seg: Segment
) -> float | None:
    """RMSE of the candidate on the trial cuts. A batched candidate predicts the gap itself in
    the same call (kept in ``c.gap_pred`` for the fill), and is scored on at most about
    TRIAL_SAMPLES frames of the trials (every k-th: the fit of each frame is independent)."""
    if c.many is not None:
        k = max(1, -(-sum(e - s for s, e in trials) // TRIAL_SAMPLES))
        preds = c.many(P, m, [*trials, seg], [k] * len(trials) + [1])
        c.gap_pred = preds.pop()
        c.trial_frames = np.concatenate([np.arange(s, e, k) for s, e in trials])
        c.trial_resid = np.concatenate(preds) - P[c.trial_frames, m]
        return _rms(c.trial_resid)
    if c.learns:  # the gap's own fit first: its training frames scale the trials' errors
        got = c.predict(P, m, ~np.isnan(P[:, m, 0]), seg)
        if got is None:
            return None
        c.gap_pred, n_gap = got
        p = 3 * len(c.donors)
    preds, frames = [], []
    for t in trials:
        v = truth_i.copy()
        v[t[0] : t[1]] = False  # the cut, so a spline cannot seed itself from it
        pred = c.predict(P, m, v, t)
        if pred is not None and c.learns:
            pred, n = pred
            pred = P[t[0] : t[1], m] + (pred - P[t[0] : t[1], m]) * np.sqrt(sample_inflation(n_gap, p) / sample_inflation(n, p))
        if pred is not None:
            preds.append(pred)
            frames.append(np.arange(*t))
    if not preds:
        return None
    c.trial_frames = np.concatenate(frames)
    c.trial_resid = np.concatenate(preds) - P[c.trial_frames, m]
    return _rms(c.trial_resid)


def _rms(resid: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(resid**2, axis=-1))))


def _rmse(P: np.ndarray, m: int, segs: list[Segment], preds: list[np.ndarray]) -> float:
    truth = np.concatenate([P[s:e, m] for s, e in segs])
    return float(np.sqrt(np.mean(np.sum((np.concatenate(preds) - truth) ** 2, axis=-1))))
