"""Timeline widgets shared by the pages: signal plots, a label track, a progress curve, a playhead.

The widgets draw what a *timeline source* gives them and hold no data of their own. A source
is any object with (duck-typed; ``labeler.timeline.TimelineModel`` is one):

- ``x0``, ``x1`` (the view, seconds), ``fps``, ``playhead`` (frame), ``selected`` (segment or -1),
  optionally ``selection`` (the set of selected segments, ``selected`` among them),
  ``set_view(x0, x1)``, ``subscribe(listener)`` (``listener(what)``);
- ``signals`` (objects with ``name`` and ``channel_names``) and ``envelope(row, n_bins)``
  returning ``x (B,), lo (B, C), hi (B, C)`` for the visible slice only;
- ``label_raster(n_px)`` -> per-pixel class and segment index, ``visible_segments()`` and
  ``segment_rows()`` (start, stop, label, flags of the segments);
- ``progress_envelope(n_bins)`` -> ``x, lo, hi``;
- optionally ``version``, an integer that changes whenever the data drawn may change: rows then
  reuse what they computed when only the playhead moved (playback repaints stay cheap).

Envelopes are drawn as pyqtgraph's ``peak`` downsampling draws them: one vertical stroke per bin
from min to max, so an hour of data costs as much to draw as a second of it. Rows paint with
QPainter (paths from ``pg.arrayToQPath``) and pull their data at paint time: a redraw is one
envelope read and one path per channel, without a scene graph to update.
Mouse: drag a plot to pan; the wheel scrolls and Ctrl + wheel zooms (``TimelineView``).
Mouse on the label track: drag a boundary to move it, drag on empty ground to draw a new
segment, click to select (Ctrl+click adds or removes, Shift+click selects a range), right-click
for a menu; the track emits signals and the page turns them into edits.
"""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6 import QtCore, QtGui, QtWidgets

from touche.ui.forms import bare_column

AXIS_W = 56  # left margin shared by every row so that their time axes line up
CLASS_COLORS = (
    (60, 60, 66),  # none
    (230, 85, 80),  # up
    (240, 150, 60),  # up_right
    (230, 210, 70),  # right
    (120, 200, 90),  # down_right
    (70, 190, 180),  # down
    (80, 140, 230),  # down_left
    (150, 100, 220),  # left
    (220, 100, 180),  # up_left
)
CHANNEL_COLORS = ((235, 90, 90), (100, 210, 110), (90, 150, 250))
PLAYHEAD_COLOR = (255, 255, 255)
GRAB_PX = 5  # how close to a boundary a press grabs it


def envelope_path(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x, y of a polyline stroking each bin from lo to hi (exact samples when lo == hi)."""
    if lo.shape[0] == 0 or np.array_equal(lo, hi):
        return x, lo
    xx = np.repeat(x, 2)
    yy = np.empty(2 * lo.shape[0], dtype=np.float64)
    yy[0::2], yy[1::2] = lo, hi
    return xx, yy


class _TimeRow:
    """Shared x mapping of custom rows: seconds <-> pixels within the area right of AXIS_W,
    and a one-entry cache of what a row computed for a view (see ``version``)."""

    def _cached(self, what: str, compute):
        src = self.source
        version = getattr(src, "version", None)
        key = (what, src.x0, src.x1, self.width(), version)
        cache = self.__dict__.setdefault("_row_cache", {})
        if version is not None and cache.get(what, (None,))[0] == key:
            return cache[what][1]
        value = compute()
        cache[what] = (key, value)
        return value

    def _x_to_px(self, x: np.ndarray | float, width: int) -> np.ndarray | float:
        src = self.source
        w = max(1, width - AXIS_W)
        return AXIS_W + (np.asarray(x) - src.x0) / max(src.x1 - src.x0, 1e-9) * w

    def _px_to_x(self, px: float, width: int) -> float:
        src = self.source
        w = max(1, width - AXIS_W)
        return src.x0 + (px - AXIS_W) / w * (src.x1 - src.x0)


def nice_ticks(x0: float, x1: float, max_ticks: int) -> np.ndarray:
    """Round tick positions (1, 2, 5 x 10^k) between x0 and x1."""
    span = max(x1 - x0, 1e-9)
    raw = span / max(1, max_ticks)
    mag = 10.0 ** np.floor(np.log10(raw))
    step = next(m * mag for m in (1, 2, 5, 10) if m * mag >= raw)
    return np.arange(np.ceil(x0 / step) * step, x1 + 1e-9, step)


def format_time(t: float, step: float) -> str:
    if step >= 60:
        h, rem = divmod(int(round(t)), 3600)
        return f"{h}:{rem // 60:02d}:{rem % 60:02d}" if h else f"{rem // 60}:{rem % 60:02d}"
    return f"{t:.{max(0, int(-np.floor(np.log10(step))))}f}"


class SignalPlot(QtWidgets.QWidget, _TimeRow):
    """One row of signals (for example a hand's x, y, z) drawn from the visible slice.

    Painted with QPainter from the source's envelope at paint time: one path per channel,
    gaps (NaN) left open; the y range follows the data but changes only when it must.
    """

    def __init__(self, source, row: int, parent: QtWidgets.QWidget | None = None, *,
                 time_axis: bool = False) -> None:
        super().__init__(parent)
        self.source, self.row = source, row
        self.signal = source.signals[row]
        self.time_axis = time_axis
        self.setMinimumHeight(50)
        self.setToolTip(f"{self.signal.name} ({', '.join(self.signal.channel_names)}): drag to pan, wheel to "
                        "scroll, Ctrl+wheel to zoom")
        self._y: tuple[float, float] | None = None
        self._pens = [QtGui.QPen(QtGui.QColor(*CHANNEL_COLORS[k % len(CHANNEL_COLORS)]), 0)
                      for k in range(len(self.signal.channel_names))]
        self.last_envelope: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def sizeHint(self) -> QtCore.QSize:
        return QtCore.QSize(800, 90)

    def redraw(self) -> None:
        self.update()

    def move_playhead(self) -> None:
        self.update()

    def _fit_y(self, lo: np.ndarray, hi: np.ndarray) -> tuple[float, float]:
        """Follow the data's range, but only when it changes by more than a little."""
        if lo.size and np.isfinite(lo).any():
            y0, y1 = float(np.nanmin(lo)), float(np.nanmax(hi))
            pad = max(0.08 * (y1 - y0), 0.02)
            y0, y1 = y0 - pad, y1 + pad
            cur = self._y
            if cur is None or y0 < cur[0] or y1 > cur[1] or (y1 - y0) < 0.6 * (cur[1] - cur[0]):
                self._y = (y0, y1)
        return self._y or (0.0, 1.0)

    def paintEvent(self, _ev) -> None:
        src = self.source
        w, h = self.width(), self.height()
        bottom = 16 if self.time_axis else 0
        ph = max(1, h - bottom - 4)
        p = QtGui.QPainter(self)
        p.fillRect(0, 0, w, h, QtGui.QColor(24, 26, 32))
        x, lo, hi = self._cached("envelope", lambda: src.envelope(self.row, max(16, w - AXIS_W)))
        self.last_envelope = (x, lo, hi)
        y0, y1 = self._fit_y(lo, hi)

        def ypx(v):
            return 2 + (y1 - np.asarray(v, dtype=np.float64)) / (y1 - y0) * ph

        # y ticks and the row's name
        p.setPen(QtGui.QColor(150, 152, 165))
        font = p.font()
        font.setPointSizeF(7.5)
        p.setFont(font)
        ticks = nice_ticks(y0, y1, max(2, ph // 28))
        tick_step = float(ticks[1] - ticks[0]) if len(ticks) > 1 else 1.0
        for v in ticks:
            yy = float(ypx(v))
            v = 0.0 if abs(v) < 1e-6 * tick_step else float(v)
            p.drawText(QtCore.QRectF(0, yy - 7, AXIS_W - 4, 14), QtCore.Qt.AlignmentFlag.AlignRight
                       | QtCore.Qt.AlignmentFlag.AlignVCenter, f"{v:g}")
            p.setPen(QtGui.QColor(45, 47, 56))
            p.drawLine(QtCore.QPointF(AXIS_W, yy), QtCore.QPointF(w, yy))
            p.setPen(QtGui.QColor(150, 152, 165))
        p.setPen(QtGui.QColor(210, 210, 220))
        metrics = QtGui.QFontMetrics(font)
        xt = AXIS_W + 4
        p.drawText(QtCore.QPointF(xt, 11), self.signal.name)
        xt += metrics.horizontalAdvance(self.signal.name) + 8
        for k, name in enumerate(self.signal.channel_names):  # the legend, in the channels' colours
            p.setPen(self._pens[k].color())
            p.drawText(QtCore.QPointF(xt, 11), name)
            xt += metrics.horizontalAdvance(name) + 6
        if len(x):
            px = np.asarray(self._x_to_px(x, w), dtype=np.float64)
            p.setClipRect(AXIS_W, 0, w - AXIS_W, h - bottom)
            for k, pen in enumerate(self._pens):
                xx, yy = envelope_path(px, lo[:, k], hi[:, k])
                p.setPen(pen)
                p.drawPath(pg.arrayToQPath(xx, ypx(yy), connect="finite"))
            p.setClipping(False)
        if self.time_axis:
            step_ticks = nice_ticks(src.x0, src.x1, max(2, (w - AXIS_W) // 90))
            step = float(step_ticks[1] - step_ticks[0]) if len(step_ticks) > 1 else 1.0
            p.setPen(QtGui.QColor(150, 152, 165))
            for t in step_ticks:
                xx = float(self._x_to_px(t, w))
                p.drawLine(QtCore.QPointF(xx, h - bottom), QtCore.QPointF(xx, h - bottom + 4))
                p.drawText(QtCore.QRectF(xx - 40, h - bottom + 2, 80, 14), QtCore.Qt.AlignmentFlag.AlignCenter,
                           format_time(float(t), step))
            p.drawText(QtCore.QRectF(0, h - bottom, AXIS_W - 4, 14), QtCore.Qt.AlignmentFlag.AlignRight, "s")
        xp = float(self._x_to_px(src.playhead / src.fps, w))
        p.setPen(QtGui.QPen(QtGui.QColor(*PLAYHEAD_COLOR), 1))
        p.drawLine(QtCore.QPointF(xp, 0), QtCore.QPointF(xp, h - bottom))
        p.end()

    def mousePressEvent(self, ev: QtGui.QMouseEvent) -> None:
        if ev.button() == QtCore.Qt.MouseButton.LeftButton:
            self._pan = (ev.position().x(), self.source.x0, self.source.x1)

    def mouseMoveEvent(self, ev: QtGui.QMouseEvent) -> None:
        pan = getattr(self, "_pan", None)
        if pan is not None:
            px0, x0, x1 = pan
            dx = (ev.position().x() - px0) / max(1, self.width() - AXIS_W) * (x1 - x0)
            self.source.set_view(x0 - dx, x1 - dx)

    def mouseReleaseEvent(self, ev: QtGui.QMouseEvent) -> None:
        self._pan = None


class LabelTrack(QtWidgets.QWidget, _TimeRow):
    """Segments as coloured regions with their class; boundaries can be dragged with the mouse."""

    boundaryMoved = QtCore.Signal(int, str, int)  # segment, "start" or "stop", new frame
    segmentDrawn = QtCore.Signal(int, int)  # start, stop frames of a new segment
    segmentClicked = QtCore.Signal(int, str)  # segment index (-1: empty ground), "" / "toggle" (Ctrl) / "extend" (Shift)
    playheadMoved = QtCore.Signal(int)
    menuRequested = QtCore.Signal(int, int, QtCore.QPoint)  # segment (-1: none), frame, global position

    def __init__(self, source, class_names: tuple[str, ...], parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.source = source
        self.class_names = class_names
        self.setMinimumHeight(34)
        self.setMouseTracking(True)
        self.setFocusPolicy(QtCore.Qt.FocusPolicy.ClickFocus)
        self.setToolTip("segments: click selects (Ctrl+click adds, Shift+click a range), drag a boundary to move "
                        "it, drag on empty ground to add one, right-click for class, prompted class and flags")
        self._drag: tuple[str, int, str, int] | None = None  # (mode, segment, side, frame)
        self._press_frame = 0
        self._lut = np.array([(*c, 255) for c in CLASS_COLORS], np.uint8)
        self._lut[0] = (24, 26, 32, 255)  # "none" is the background

    def sizeHint(self) -> QtCore.QSize:
        return QtCore.QSize(800, 40)

    # --- drawing ---------------------------------------------------------------------
    def paintEvent(self, _ev) -> None:
        src = self.source
        p = QtGui.QPainter(self)
        w, h = self.width(), self.height()
        p.fillRect(0, 0, w, h, QtGui.QColor(24, 26, 32))
        p.setPen(QtGui.QColor(200, 200, 210))
        p.drawText(QtCore.QRect(4, 0, AXIS_W - 6, h), QtCore.Qt.AlignmentFlag.AlignVCenter, "labels")
        n_px = max(1, w - AXIS_W)
        cls, _idx = self._cached("raster", lambda: src.label_raster(n_px))
        rgba = self._lut[np.clip(cls.astype(np.int64), 0, len(self._lut) - 1)][None]  # (1, n_px, 4)
        img = QtGui.QImage(rgba.data, n_px, 1, 4 * n_px, QtGui.QImage.Format.Format_RGBA8888)
        p.drawImage(QtCore.QRectF(AXIS_W, 3, n_px, h - 6), img)
        i0, i1 = src.visible_segments()
        rows = src.segment_rows()
        chosen = getattr(src, "selection", None) or {src.selected}
        if i1 - i0 <= 400:
            font = p.font()
            font.setPointSizeF(8)
            p.setFont(font)
            for i in range(i0, i1):
                start, stop, label, flags = (int(v) for v in rows[i])
                xa = float(self._x_to_px(start / src.fps, w))
                xz = float(self._x_to_px(stop / src.fps, w))
                pen = QtGui.QPen(QtGui.QColor(255, 255, 255, 200))
                pen.setWidth(3 if i == src.selected else 2 if i in chosen else 1)
                p.setPen(pen)
                if i in chosen:
                    p.drawRect(QtCore.QRectF(xa, 2, xz - xa, h - 4))
                p.drawLine(QtCore.QPointF(xa, 3), QtCore.QPointF(xa, h - 3))
                p.drawLine(QtCore.QPointF(xz, 3), QtCore.QPointF(xz, h - 3))
                if flags & 16:  # BAD: hatched
                    p.fillRect(QtCore.QRectF(xa, 3, xz - xa, h - 6),
                               QtGui.QBrush(QtGui.QColor(0, 0, 0, 150), QtCore.Qt.BrushStyle.BDiagPattern))
                if xz - xa > 30:
                    p.setPen(QtGui.QColor(15, 15, 20))
                    p.drawText(QtCore.QRectF(xa + 2, 0, xz - xa - 4, h), QtCore.Qt.AlignmentFlag.AlignCenter,
                               self.class_names[label] if 0 <= label < len(self.class_names) else str(label))
        if self._drag is not None and self._drag[0] in ("draw", "move"):
            mode, _, _, frame = self._drag
            xa = float(self._x_to_px(self._press_frame / src.fps, w)) if mode == "draw" else None
            xf = float(self._x_to_px(frame / src.fps, w))
            p.setPen(QtGui.QPen(QtGui.QColor(255, 255, 0), 2))
            if xa is not None:
                p.drawRect(QtCore.QRectF(min(xa, xf), 2, abs(xf - xa), h - 4))
            else:
                p.drawLine(QtCore.QPointF(xf, 0), QtCore.QPointF(xf, h))
        xp = float(self._x_to_px(src.playhead / src.fps, w))
        p.setPen(QtGui.QPen(QtGui.QColor(*PLAYHEAD_COLOR), 1))
        p.drawLine(QtCore.QPointF(xp, 0), QtCore.QPointF(xp, h))
        p.end()

    # --- mouse -----------------------------------------------------------------------
    def frame_at_px(self, px: float) -> int:
        return int(round(self._px_to_x(px, self.width()) * self.source.fps))

    def boundary_at_px(self, px: float) -> tuple[int, str] | None:
        src = self.source
        i0, i1 = src.visible_segments()
        rows = src.segment_rows()
        best, best_d = None, GRAB_PX + 1e-9
        for i in range(i0, min(i1, i0 + 400)):
            for side, frame in (("start", int(rows[i][0])), ("stop", int(rows[i][1]))):
                d = abs(float(self._x_to_px(frame / src.fps, self.width())) - px)
                if d <= best_d:
                    best, best_d = (i, side), d
        return best

    def segment_at_px(self, px: float) -> int:
        _, idx = self.source.label_raster(max(1, self.width() - AXIS_W))
        return int(idx[int(np.clip(px - AXIS_W, 0, len(idx) - 1))])

    def mousePressEvent(self, ev: QtGui.QMouseEvent) -> None:
        px = ev.position().x()
        if ev.button() == QtCore.Qt.MouseButton.RightButton:
            self.menuRequested.emit(self.segment_at_px(px), self.frame_at_px(px), ev.globalPosition().toPoint())
            return
        if ev.button() != QtCore.Qt.MouseButton.LeftButton:
            return
        frame = self.frame_at_px(px)
        hit = self.boundary_at_px(px)
        self._press_frame = frame
        if hit is not None:
            self._drag = ("move", hit[0], hit[1], frame)
        else:
            self._drag = ("click", self.segment_at_px(px), "", frame)
        self.update()

    def mouseMoveEvent(self, ev: QtGui.QMouseEvent) -> None:
        px = ev.position().x()
        if self._drag is None:
            shape = QtCore.Qt.CursorShape.SizeHorCursor if self.boundary_at_px(px) else QtCore.Qt.CursorShape.ArrowCursor
            self.setCursor(shape)
            return
        mode, seg, side, _ = self._drag
        frame = self.frame_at_px(px)
        if mode == "click" and seg < 0 and abs(frame - self._press_frame) >= 2:
            mode = "draw"
        self._drag = (mode, seg, side, frame)
        self.update()

    def mouseReleaseEvent(self, ev: QtGui.QMouseEvent) -> None:
        if self._drag is None:
            return
        mode, seg, side, _ = self._drag
        frame = self.frame_at_px(ev.position().x())
        self._drag = None
        if mode == "move" and frame != self._press_frame:
            self.boundaryMoved.emit(seg, side, frame)
        elif mode == "draw":
            a, z = sorted((self._press_frame, frame))
            if z > a:
                self.segmentDrawn.emit(a, z)
        else:
            mods = ev.modifiers()
            mode = ("toggle" if mods & QtCore.Qt.KeyboardModifier.ControlModifier
                    else "extend" if mods & QtCore.Qt.KeyboardModifier.ShiftModifier else "")
            self.segmentClicked.emit(seg, mode)
            self.playheadMoved.emit(frame)
        self.update()


class ProgressCurve(QtWidgets.QWidget, _TimeRow):
    """The progress curve (0..1) over the view; a press or a stroke sets its values."""

    progressDragged = QtCore.Signal(object, object)  # frames (K,) int, values (K,) float of one stroke

    def __init__(self, source, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.source = source
        self.setMinimumHeight(48)
        self.setToolTip("progress (0 to 1) of each segment: press or draw a stroke to hand-edit it (kept monotonic)")
        self._drag: tuple[int, float] | None = None
        self._stroke: list[tuple[int, float]] = []

    def sizeHint(self) -> QtCore.QSize:
        return QtCore.QSize(800, 60)

    def _y(self, v: np.ndarray | float) -> np.ndarray | float:
        h = self.height()
        return (h - 4) - np.asarray(v) * (h - 8)

    def paintEvent(self, _ev) -> None:
        src = self.source
        p = QtGui.QPainter(self)
        w, h = self.width(), self.height()
        p.fillRect(0, 0, w, h, QtGui.QColor(24, 26, 32))
        p.setPen(QtGui.QColor(200, 200, 210))
        p.drawText(QtCore.QRect(4, 0, AXIS_W - 6, h), QtCore.Qt.AlignmentFlag.AlignVCenter, "progress")
        p.setPen(QtGui.QPen(QtGui.QColor(70, 72, 80), 1, QtCore.Qt.PenStyle.DotLine))
        for v in (0.0, 0.5, 1.0):
            y = float(self._y(v))
            p.drawLine(QtCore.QPointF(AXIS_W, y), QtCore.QPointF(w, y))
        x, lo, hi = self._cached("progress", lambda: src.progress_envelope(max(16, w - AXIS_W)))
        xx, yy = envelope_path(x, lo, hi)
        if len(xx):
            path = pg.arrayToQPath(np.asarray(self._x_to_px(xx, w), np.float64), np.asarray(self._y(yy), np.float64))
            p.setPen(QtGui.QPen(QtGui.QColor(120, 200, 255), 0))  # cosmetic: strokes fast
            p.drawPath(path)
        if self._drag is not None:
            p.setPen(QtGui.QPen(QtGui.QColor(255, 255, 0), 2))
            pts = [QtCore.QPointF(float(self._x_to_px(f / src.fps, w)), float(self._y(v))) for f, v in self._stroke]
            if len(pts) > 1:
                p.drawPolyline(pts)
            f, v = self._drag
            p.drawEllipse(QtCore.QPointF(float(self._x_to_px(f / src.fps, w)), float(self._y(v))), 4, 4)
        xp = float(self._x_to_px(src.playhead / src.fps, w))
        p.setPen(QtGui.QPen(QtGui.QColor(*PLAYHEAD_COLOR), 1))
        p.drawLine(QtCore.QPointF(xp, 0), QtCore.QPointF(xp, h))
        p.end()

    def _at(self, ev: QtGui.QMouseEvent) -> tuple[int, float]:
        pos = ev.position()
        frame = int(round(self._px_to_x(pos.x(), self.width()) * self.source.fps))
        value = float(np.clip(((self.height() - 4) - pos.y()) / max(1, self.height() - 8), 0, 1))
        return frame, value

    def mousePressEvent(self, ev: QtGui.QMouseEvent) -> None:
        if ev.button() == QtCore.Qt.MouseButton.LeftButton:
            self._drag = self._at(ev)
            self._stroke = [self._drag]
            self.update()

    def mouseMoveEvent(self, ev: QtGui.QMouseEvent) -> None:
        if self._drag is not None:
            self._drag = self._at(ev)
            self._stroke.append(self._drag)
            self.update()

    def mouseReleaseEvent(self, ev: QtGui.QMouseEvent) -> None:
        if self._drag is not None:
            self._stroke.append(self._at(ev))
            frames = np.array([f for f, _ in self._stroke], dtype=np.int64)
            values = np.array([v for _, v in self._stroke], dtype=np.float64)
            self._drag, self._stroke = None, []
            self.progressDragged.emit(frames, values)
            self.update()


class TimelineView(QtWidgets.QWidget):
    """Signal plots, label track and progress curve stacked on one time axis, with a playhead.

    The wheel scrolls; Ctrl + wheel zooms around the pointer.
    """

    def __init__(self, source, class_names: tuple[str, ...], parent: QtWidgets.QWidget | None = None,
                 show_progress: bool = True) -> None:
        super().__init__(parent)
        self.source = source
        _, layout = bare_column(self)
        layout.setSpacing(1)
        n = len(source.signals)
        self.plots = [SignalPlot(source, k, time_axis=k == n - 1) for k in range(n)]  # one time axis, at the bottom
        for p in self.plots:
            layout.addWidget(p, 2)
        self.labels = LabelTrack(source, class_names)
        layout.addWidget(self.labels, 1)
        self.progress = ProgressCurve(source) if show_progress else None
        if self.progress is not None:
            layout.addWidget(self.progress, 1)
        source.subscribe(self._on_source)

    def _on_source(self, what: str) -> None:
        if what in ("view", "data"):
            self.redraw()
        elif what in ("playhead", "selection"):
            for p in self.plots:
                p.move_playhead()
            self.labels.update()
            if self.progress is not None:
                self.progress.update()

    def redraw(self) -> None:
        for p in self.plots:
            p.redraw()
        self.labels.update()
        if self.progress is not None:
            self.progress.update()

    def wheelEvent(self, ev: QtGui.QWheelEvent) -> None:
        steps = ev.angleDelta().y() / 120.0
        src = self.source
        if ev.modifiers() & QtCore.Qt.KeyboardModifier.ControlModifier:
            w = max(1, self.width() - AXIS_W)
            centre = src.x0 + (ev.position().x() - AXIS_W) / w * (src.x1 - src.x0)
            src.zoom(1.25 ** steps, centre)
        else:
            src.scroll(-0.1 * steps)
        ev.accept()
