"""The Qt-free timeline model: view range, playhead, selection and what is visible in it.

``TimelineModel`` reads only the visible slice of a stream. Frames come in blocks of
``BLOCK`` frames through a small LRU cache; every block read also feeds an *overview* of
min/max per ``BIN`` frames (and a coarser one per ``BIN2`` frames for whole-stream
views), and ``fill_overview`` fills the rest a few blocks at a time (the
page calls it from an idle timer, nearest blocks first). Zoomed out, ``envelope`` draws from
the overview (a min/max envelope, as pyqtgraph's ``hdf5.py`` example does); zoomed in, from
the frames themselves (up to ``RAW_BLOCKS`` blocks in view). Overview entries not yet read
are NaN and show as gaps until the idle filling reaches them.

The label track is a raster: per pixel, the class of the first segment overlapping it, so a
10-hour stream with thousands of segments costs one vectorised ``searchsorted`` per redraw.
Times on the axis are ``frame / fps`` seconds.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from labeler.edits import EditSession

BLOCK = 4096  # frames per read (the store's chunk rows)
BIN = 32  # frames per overview entry
BIN2 = 1024  # frames per entry of the coarse overview (whole-stream views)
CACHE_BLOCKS = 192
RAW_BLOCKS = 8  # views up to this many blocks are drawn from the frames, wider ones from the overview


@dataclass(frozen=True)
class Signal:
    """One plot row: a per-frame dataset, the columns drawn, their names."""

    name: str
    field: str
    columns: tuple[int, ...]
    channel_names: tuple[str, ...]
    joint: int | None = None  # for (N, J, 3) mocap datasets
    point: int | None = None  # for (N, 2, 3) blades: 0 tip, 1 hilt
    unit: str = "m"

    def select(self, block: np.ndarray) -> np.ndarray:
        b = block
        if self.joint is not None:
            b = b[:, self.joint]
        if self.point is not None:
            b = b[:, self.point]
        b = b.reshape(b.shape[0], -1) if b.ndim > 1 else b[:, None]
        return b[:, list(self.columns)].astype(np.float32)


def gesture_signals() -> list[Signal]:
    xyz = ("x", "y", "z")
    return [
        Signal("right hand", "right", (0, 1, 2), xyz),
        Signal("left hand", "left", (0, 1, 2), xyz),
        Signal("head", "head", (0, 1, 2), xyz),
        Signal("tracked", "tracked", (0, 1, 2), ("head", "left", "right"), unit=""),
    ]


def mocap_signals(joints: list[str]) -> list[Signal]:
    xyz = ("x", "y", "z")
    hips = joints.index("hips") if "hips" in joints else 0
    return [
        Signal("sword tip", "sword", (0, 1, 2), xyz, point=0),
        Signal("opponent tip", "opponent_sword", (0, 1, 2), xyz, point=0),
        Signal("hips", "joint_pos", (0, 1, 2), xyz, joint=hips),
    ]


class _SignalSource:
    """Blocks of one signal with an LRU cache and a min/max overview per ``BIN`` frames."""

    def __init__(self, session: EditSession, stream: str, signal: Signal) -> None:
        self.session, self.stream, self.signal = session, stream, signal
        self.n = session.n_frames(stream)
        c = len(signal.columns)
        n_bins = (self.n + BIN - 1) // BIN
        self.lo = np.full((n_bins, c), np.nan, np.float32)
        self.hi = np.full((n_bins, c), np.nan, np.float32)
        n2 = (self.n + BIN2 - 1) // BIN2
        self.lo2 = np.full((n2, c), np.nan, np.float32)
        self.hi2 = np.full((n2, c), np.nan, np.float32)
        self.n_blocks = (self.n + BLOCK - 1) // BLOCK
        self.done = np.zeros(self.n_blocks, bool)
        self.n_done = 0
        self._cache: OrderedDict[int, np.ndarray] = OrderedDict()

    def block(self, k: int) -> np.ndarray:
        b = self._cache.get(k)
        if b is not None:
            self._cache.move_to_end(k)
            return b
        a = k * BLOCK
        z = min(self.n, a + BLOCK)
        b = self.signal.select(self.session.read(self.stream, self.signal.field, a, z))
        self._cache[k] = b
        if len(self._cache) > CACHE_BLOCKS:
            self._cache.popitem(last=False)
        if not self.done[k]:
            self._summarise(k, b)
        return b

    def _summarise(self, k: int, b: np.ndarray) -> None:
        m = b.shape[0]
        full = (m // BIN) * BIN
        i0 = k * BLOCK // BIN
        if full:
            r = b[:full].reshape(-1, BIN, b.shape[1])
            self.lo[i0:i0 + full // BIN] = r.min(axis=1)
            self.hi[i0:i0 + full // BIN] = r.max(axis=1)
        if full < m:
            self.lo[i0 + full // BIN] = b[full:].min(axis=0)
            self.hi[i0 + full // BIN] = b[full:].max(axis=0)
        j0, j1 = k * BLOCK // BIN2, (k * BLOCK + m + BIN2 - 1) // BIN2  # BLOCK is a multiple of BIN2
        e0 = j0 * (BIN2 // BIN)
        e1 = min(self.lo.shape[0], j1 * (BIN2 // BIN))
        per = BIN2 // BIN
        lo, hi = self.lo[e0:e1], self.hi[e0:e1]
        starts = np.arange(0, lo.shape[0], per)
        self.lo2[j0:j0 + starts.size] = np.minimum.reduceat(lo, starts, axis=0)
        self.hi2[j0:j0 + starts.size] = np.maximum.reduceat(hi, starts, axis=0)
        self.done[k] = True
        self.n_done += 1

    def frames(self, a: int, z: int) -> np.ndarray:
        a, z = max(0, a), min(self.n, z)
        if z <= a:
            return np.zeros((0, len(self.signal.columns)), np.float32)
        k0, k1 = a // BLOCK, (z - 1) // BLOCK
        parts = [self.block(k) for k in range(k0, k1 + 1)]
        data = parts[0] if len(parts) == 1 else np.concatenate(parts)
        return data[a - k0 * BLOCK: z - k0 * BLOCK]

    def fill(self, near: int, max_blocks: int) -> int:
        """Summarise up to ``max_blocks`` unread blocks, nearest to frame ``near`` first."""
        todo = np.flatnonzero(~self.done)
        if todo.size == 0:
            return 0
        order = todo[np.argsort(np.abs(todo - near // BLOCK), kind="stable")][:max_blocks]
        for k in order:
            a = int(k) * BLOCK
            z = min(self.n, a + BLOCK)
            self._summarise(int(k), self.signal.select(self.session.read(self.stream, self.signal.field, a, z)))
        return int(order.size)


Listener = Callable[[str], None]


class TimelineModel:
    """View range, playhead, selection and playback state over one stream or clip."""

    def __init__(self, session: EditSession, stream: str, signals: list[Signal] | None = None,
                 window_s: float = 30.0) -> None:
        self.session = session
        self.stream = stream
        self.fps = session.state(stream).fps
        if signals is None:
            if session.kind == "gestures":
                signals = gesture_signals()
            else:
                signals = mocap_signals(list(session.dataset.skeleton.joints))
        self.signals = signals
        self._sources = [_SignalSource(session, stream, s) for s in signals]
        self.n_frames = session.n_frames(stream)
        self.playhead = 0
        self.selected = -1  # the segment selected last (the anchor of a range)
        self.selection: set[int] = set()  # every selected segment (the anchor among them)
        self.playing = False
        self.speed = 1.0
        self.loop = False
        self.loop_range: tuple[int, int] | None = None
        self.ended = ""  # why playback stopped by itself: "segment" or "stream" ('' while playing)
        self._pos = 0.0  # the playhead during playback, with the fraction of a frame
        self.x0, self.x1 = 0.0, min(window_s, self.duration) if self.duration > 0 else 1.0
        self._listeners: list[Listener] = []
        self._edits = 0
        session.subscribe(self._on_session)

    # --- events ------------------------------------------------------------------------
    def subscribe(self, listener: Listener) -> None:
        """``listener(what)``: view, playhead, selection, data, playback."""
        self._listeners.append(listener)

    def close(self) -> None:
        """Stop listening to the session (the page calls it when it shows another stream)."""
        self.session.unsubscribe(self._on_session)
        self._listeners.clear()

    def _emit(self, what: str) -> None:
        for fn in list(self._listeners):
            fn(what)

    def _on_session(self, what: str, stream: str | None) -> None:
        if what == "saved" or (what == "trim" and stream == self.stream):
            self.reload()
        elif stream == self.stream and what in ("segments", "progress", "flags"):
            n = len(self.session.segments(self.stream))
            self.selection = {i for i in self.selection if i < n}
            if self.selected >= n:
                self.selected = -1
            self._edits += 1
            self._emit("data")

    def reload(self) -> None:
        """Re-read after a save or a trim (frame counts and coordinates change)."""
        if self.stream not in self.session.names():
            return
        self._sources = [_SignalSource(self.session, self.stream, s) for s in self.signals]
        self.n_frames = self.session.n_frames(self.stream)
        self.playhead = min(self.playhead, max(0, self.n_frames - 1))
        n = len(self.session.segments(self.stream)) if self.session.kind == "gestures" else 0
        self.selection = {i for i in self.selection if i < n}  # a save keeps the rows (a trim may drop some)
        self.selected = self.selected if self.selected < n else -1
        self._edits += 1
        self.set_view(self.x0, self.x1)
        self._emit("data")

    @property
    def version(self) -> int:
        """Changes whenever what the rows draw may change (edits, reloads, overview filled)."""
        return self._edits + sum(src.n_done for src in self._sources)

    # --- view --------------------------------------------------------------------------
    @property
    def duration(self) -> float:
        return self.n_frames / self.fps if self.fps else 0.0

    def set_view(self, x0: float, x1: float) -> None:
        span = max(float(x1) - float(x0), 10.0 / self.fps)
        span = min(span, max(self.duration, 10.0 / self.fps))
        x0 = min(max(0.0, float(x0)), max(0.0, self.duration - span))
        if (x0, x0 + span) != (self.x0, self.x1):
            self.x0, self.x1 = x0, x0 + span
            self._emit("view")

    def zoom(self, factor: float, centre: float | None = None) -> None:
        """``factor`` > 1 zooms in around ``centre`` seconds (the view's middle by default)."""
        c = (self.x0 + self.x1) / 2 if centre is None else centre
        self.set_view(c - (c - self.x0) / factor, c + (self.x1 - c) / factor)

    def scroll(self, fraction: float) -> None:
        d = (self.x1 - self.x0) * fraction
        self.set_view(self.x0 + d, self.x1 + d)

    def view_frames(self) -> tuple[int, int]:
        return int(np.floor(self.x0 * self.fps)), min(self.n_frames, int(np.ceil(self.x1 * self.fps)) + 1)

    def show_all(self) -> None:
        self.set_view(0.0, self.duration)

    # --- playhead, selection, playback -------------------------------------------------
    def set_playhead(self, frame: int, follow: bool = True) -> None:
        f = int(min(max(0, frame), max(0, self.n_frames - 1)))
        self._pos = float(f)
        self._move_playhead(f, follow)

    def _move_playhead(self, f: int, follow: bool) -> None:
        if f != self.playhead:
            self.playhead = f
            self._emit("playhead")
        if follow:
            t = f / self.fps
            if not self.x0 <= t <= self.x1:
                span = self.x1 - self.x0
                self.set_view(t - 0.1 * span, t + 0.9 * span)

    def step(self, frames: int) -> None:
        self.set_playhead(self.playhead + int(frames))

    def select(self, index: int, jump: bool = True, mode: str = "") -> None:
        """Select segment ``index`` (-1: none). ``mode`` "toggle" adds or removes it (Ctrl+click),
        "extend" selects the range from the last one selected (Shift+click); "" selects it alone."""
        seg = self.session.segments(self.stream)
        index = int(index) if 0 <= index < len(seg) else -1
        if mode and index < 0:
            return  # Ctrl/Shift+click on empty ground keeps the selection
        if mode == "toggle":
            self.selection ^= {index}
            index = index if index in self.selection else (max(self.selection) if self.selection else -1)
        elif mode == "extend" and self.selected >= 0:
            lo, hi = sorted((self.selected, index))
            self.selection = set(range(lo, hi + 1))
        else:
            self.selection = {index} if index >= 0 else set()
        self.selected = index
        if index >= 0 and jump:
            self.set_playhead(int(seg["start"][index]))
            a, z = int(seg["start"][index]) / self.fps, int(seg["stop"][index]) / self.fps
            if a < self.x0 or z > self.x1:
                span = max(self.x1 - self.x0, (z - a) * 1.5)
                self.set_view((a + z) / 2 - span / 2, (a + z) / 2 + span / 2)
        self._emit("selection")

    def select_in_view(self) -> None:
        """Select every segment overlapping the view."""
        i0, i1 = self.visible_segments()
        self.selection = set(range(i0, i1))
        self.selected = i1 - 1 if i1 > i0 else -1
        self._emit("selection")

    def selected_indices(self) -> list[int]:
        """The selected segments, in order."""
        return sorted(self.selection)

    def select_next(self, direction: int = 1) -> None:
        seg = self.session.segments(self.stream)
        if not len(seg):
            return
        if self.selected >= 0:
            i = self.selected + direction
        else:
            i = int(np.searchsorted(seg["start"], self.playhead, side="right" if direction > 0 else "left"))
            i = i if direction > 0 else i - 1
        self.select(int(np.clip(i, 0, len(seg) - 1)))

    def set_playing(self, playing: bool) -> None:
        """Start or stop playback. Started with a segment selected and the playhead outside it (or at its
        end), playback starts at the segment's start; at the end of the stream, from the start."""
        self.playing = bool(playing)
        if self.playing:
            self.ended = ""
            a, z = self._loop_span()
            if not a <= self.playhead < z - 1:
                self.set_playhead(a)
            self._pos = float(self.playhead)
        self._emit("playback")

    def set_speed(self, speed: float) -> None:
        self.speed = float(np.clip(speed, 0.0625, 8.0))
        self._emit("playback")

    def set_loop(self, loop: bool) -> None:
        self.loop = bool(loop)
        self._emit("playback")

    def advance(self, seconds: float) -> None:
        """Move the playhead by wall-clock ``seconds`` of playback (speed, loop applied).

        The position keeps its fraction of a frame between calls, so any speed at any frame
        rate plays at its rate however often this is called. Without ``loop`` playback stops at
        the end of the selected segment (or of the stream) and ``ended`` says which."""
        if not self.playing:
            return
        f = self._pos + seconds * self.speed * self.fps
        a, z = self._loop_span()
        if f >= z:
            if self.loop:
                f = a + (f - a) % max(1, z - a)
            else:
                f = z - 1
                self.playing = False
                self.ended = "segment" if self.selected >= 0 else "stream"
        self._pos = f
        self._move_playhead(int(f), True)
        if not self.playing:
            self._emit("playback")

    def _loop_span(self) -> tuple[int, int]:
        if self.selected >= 0:
            s = self.session.segments(self.stream)[self.selected]
            return int(s["start"]), int(s["stop"])
        if self.loop_range is not None:
            return self.loop_range
        return 0, self.n_frames

    # --- what is visible ---------------------------------------------------------------
    def envelope(self, row: int, n_bins: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x (B,) seconds, lo (B, C), hi (B, C) of signal ``row`` over the view.

        With fewer frames than bins the frames themselves come back (lo == hi).
        """
        src = self._sources[row]
        f0, f1 = self.view_frames()
        n_bins = max(1, int(n_bins))
        if f1 <= f0:
            empty = np.zeros((0, len(src.signal.columns)), np.float32)
            return np.zeros(0), empty, empty
        per_bin = (f1 - f0) / n_bins
        if per_bin <= 1.0:
            data = src.frames(f0, f1)
            x = np.arange(f0, f0 + data.shape[0]) / self.fps
            return x, data, data
        if per_bin < BIN or f1 - f0 <= RAW_BLOCKS * BLOCK:
            data = src.frames(f0, f1)
            edges = np.unique(np.linspace(0, data.shape[0], n_bins + 1).astype(np.int64))
            lo = np.minimum.reduceat(data, edges[:-1], axis=0)
            hi = np.maximum.reduceat(data, edges[:-1], axis=0)
            x = (f0 + edges[:-1]) / self.fps
            return x, lo, hi
        size = BIN2 if per_bin >= BIN2 else BIN
        lo_lv, hi_lv = (src.lo2, src.hi2) if size == BIN2 else (src.lo, src.hi)
        b0, b1 = f0 // size, (f1 + size - 1) // size
        lo_all, hi_all = lo_lv[b0:b1], hi_lv[b0:b1]
        edges = np.unique(np.linspace(0, lo_all.shape[0], n_bins + 1).astype(np.int64))
        with np.errstate(invalid="ignore"):
            lo = np.fmin.reduceat(lo_all, edges[:-1], axis=0)
            hi = np.fmax.reduceat(hi_all, edges[:-1], axis=0)
        x = (b0 + edges[:-1]) * size / self.fps
        return x, lo, hi

    def overview_complete(self) -> bool:
        return all(bool(s.done.all()) for s in self._sources)

    def fill_overview(self, max_blocks: int = 4) -> int:
        """Summarise a few more blocks (nearest to the view first); returns how many."""
        near = int((self.x0 + self.x1) / 2 * self.fps)
        done = 0
        for s in self._sources:
            done += s.fill(near, max_blocks - done)
            if done >= max_blocks:
                break
        return done

    def label_raster(self, n_px: int) -> tuple[np.ndarray, np.ndarray]:
        """Per pixel of the view: the class of the first overlapping segment (0: none) and
        the index of that segment (-1: none)."""
        seg = self.session.segments(self.stream)
        n_px = max(1, int(n_px))
        edges = (self.x0 + (self.x1 - self.x0) * np.arange(n_px + 1) / n_px) * self.fps
        lo, hi = edges[:-1], edges[1:]
        if len(seg) == 0:
            return np.zeros(n_px, np.int8), np.full(n_px, -1, np.int64)
        i = np.searchsorted(seg["stop"], lo, side="right")
        ic = np.minimum(i, len(seg) - 1)
        hit = (i < len(seg)) & (seg["start"][ic] < hi)
        cls = np.where(hit, seg["label"][ic], 0).astype(np.int8)
        return cls, np.where(hit, ic, -1)

    def visible_segments(self) -> tuple[int, int]:
        """Index range [i0, i1) of the segments overlapping the view."""
        seg = self.session.segments(self.stream)
        f0, f1 = self.view_frames()
        return int(np.searchsorted(seg["stop"], f0, side="right")), int(np.searchsorted(seg["start"], f1, side="left"))

    def segment_rows(self) -> np.ndarray:
        """(M, 4) start, stop, label, flags of the stream's segments."""
        seg = self.session.segments(self.stream)
        return np.column_stack([seg["start"], seg["stop"], seg["label"], seg["flags"]]).astype(np.int64)

    def progress_envelope(self, n_bins: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x, lo, hi of the progress curve over the view (exact when zoomed in).

        Zoomed out, each bin spans [min, max] of a curve that is 0 between segments and
        non-decreasing inside them, computed from two lookups per bin.
        """
        f0, f1 = self.view_frames()
        n_bins = max(1, int(n_bins))
        if f1 - f0 <= 4 * n_bins:
            _, p = self.session.labels(self.stream, f0, f1)
            x = np.arange(f0, f0 + p.shape[0]) / self.fps
            return x, p, p
        edges = np.linspace(f0, f1, n_bins + 1).astype(np.int64)
        a, z = edges[:-1], np.maximum(edges[1:], edges[:-1] + 1)
        seg = self.session.segments(self.stream)
        if len(seg) == 0:
            zero = np.zeros(n_bins, np.float32)
            return a / self.fps, zero, zero
        starts, stops = seg["start"], seg["stop"]
        first = np.searchsorted(stops, a, side="right")  # first segment ending after a
        last = np.searchsorted(starts, z, side="left") - 1  # last segment starting before z
        p_end = self.session.progress_at(self.stream, np.minimum(z, stops[np.clip(last, 0, len(seg) - 1)]) - 1)
        p_start = self.session.progress_at(self.stream, a)
        n_over = last - first + 1
        fc = np.clip(first, 0, len(seg) - 1)
        inside_one = (n_over == 1) & (starts[fc] <= a) & (stops[fc] >= z)
        lo = np.where(inside_one, p_start, 0.0)
        hi = np.where(n_over >= 2, 1.0, np.where(n_over == 1, p_end, 0.0))
        return a / self.fps, lo.astype(np.float32), hi.astype(np.float32)

    def frame_at(self, x: float) -> int:
        return int(round(x * self.fps))
