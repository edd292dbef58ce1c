"""``ImportPage``: the view of :class:`collector.mocap.import_session.ImportSession`.

Left: the file list (status per file) and the actions. Right, above: a 3D preview
(``touche.ui.scene.SceneView``) of the mapped skeleton with the file's markers beside it, in the
clip's character space (``collector.mocap.import_display``), and the report; below: one marker's
trajectory before (a broad pale band, broken at gaps) and after cleaning (a thin line), X/Y/Z in
metres, Y up, over its gaps shaded by the method that filled each (hatched red: left open). The
marker list and the 3D view colour the fill methods the same way. The page only reads the
session and forwards user input to it.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pyqtgraph as pg
from PySide6 import QtCore, QtGui, QtWidgets

from collector.mocap.clean import FILL_METHODS
from collector.mocap.import_display import RECORDED
from collector.mocap.import_session import ImportSession
from touche import ToucheError
from touche.data.schema import CLASSES, CLIP_KINDS
from touche.ui.forms import bare_column
from touche.ui.page import Page

AXIS_COLORS = ((255, 110, 90), (110, 220, 120), (90, 150, 255))  # x y z, as touche.ui.live_plots
BACKGROUND = (24, 26, 32)  # the plots' and the 3D view's background
RECORDED_COLOR = (255, 191, 64)  # touche.ui.scene.MARKER_COLOR
FILL_COLORS = {"rigid": (60, 200, 230), "pattern": (175, 115, 255), "spline": (255, 105, 180),
               "two_markers": (120, 230, 120), "low_rank": (255, 125, 45), "open": (230, 60, 60)}
SELECTED_COLOR = (1.0, 1.0, 1.0, 0.9)
ERROR_STYLE, WARNING_STYLE = "color: #e07060;", "color: #e0b050;"
FILE_FILTER = "Motion capture (*.c3d *.C3D *.csv *.bvh);;All files (*)"


def method_name(key: str) -> str:
    return key.replace("_", " ")


def rgba(rgb: tuple[int, int, int], alpha: float = 1.0) -> tuple[float, float, float, float]:
    return (rgb[0] / 255, rgb[1] / 255, rgb[2] / 255, alpha)


def fill_icon(summary: dict[str, int], size: tuple[int, int] = (22, 10)) -> QtGui.QIcon:
    """A small bar of a marker's gap frames by fill method (empty frame: no gaps)."""
    w, h = size
    pm = QtGui.QPixmap(w, h)
    pm.fill(QtCore.Qt.GlobalColor.transparent)
    p = QtGui.QPainter(pm)
    total = sum(summary.values())
    x = 0.0
    for key in (*FILL_METHODS, "open"):
        n = summary.get(key, 0)
        if n:
            p.fillRect(QtCore.QRectF(x, 0, w * n / total, h), QtGui.QColor(*FILL_COLORS[key]))
            x += w * n / total
    p.setPen(QtGui.QColor(140, 140, 150))
    p.drawRect(0, 0, w - 1, h - 1)
    p.end()
    return QtGui.QIcon(pm)


class GapBands(pg.GraphicsObject):
    """Vertical bands over the whole height of a plot: (t0, t1, colour key) each, painted in one go."""

    def __init__(self) -> None:
        super().__init__()
        self.bands: list[tuple[float, float, str]] = []

    def set_bands(self, bands: list[tuple[float, float, str]]) -> None:
        self.prepareGeometryChange()
        self.bands = list(bands)
        self.update()

    def viewRangeChanged(self) -> None:
        self.prepareGeometryChange()

    def boundingRect(self) -> QtCore.QRectF:
        vr = self.viewRect()
        if vr is None or not self.bands:
            return QtCore.QRectF()
        x0, x1 = min(b[0] for b in self.bands), max(b[1] for b in self.bands)
        return QtCore.QRectF(x0, vr.top(), x1 - x0, vr.height())

    def paint(self, p: QtGui.QPainter, *args) -> None:
        vr = self.viewRect()
        if vr is None:
            return
        for t0, t1, key in self.bands:
            color = QtGui.QColor(*FILL_COLORS[key])
            pen = QtGui.QPen(color)
            pen.setCosmetic(True)  # a one-frame gap stays visible, zoomed out
            p.setPen(pen)
            color.setAlpha(70)
            style = QtCore.Qt.BrushStyle.BDiagPattern if key == "open" else QtCore.Qt.BrushStyle.SolidPattern
            if key == "open":
                color.setAlpha(200)
            brush = QtGui.QBrush(color, style)
            brush.setTransform(QtGui.QTransform(p.worldTransform().inverted()[0]))  # hatch in pixels
            p.setBrush(brush)
            p.drawRect(QtCore.QRectF(t0, vr.top(), t1 - t0, vr.height()))


class ImportPage(Page):
    def __init__(self, session: ImportSession, parent: QtWidgets.QWidget | None = None, *, with_3d: bool = True) -> None:
        super().__init__(parent)
        self.session = session
        root = QtWidgets.QHBoxLayout(self)
        root.setContentsMargins(4, 4, 4, 4)
        split = QtWidgets.QSplitter(QtCore.Qt.Orientation.Horizontal)
        root.addWidget(split)
        split.addWidget(self._build_files())
        right = QtWidgets.QSplitter(QtCore.Qt.Orientation.Vertical)
        top = QtWidgets.QSplitter(QtCore.Qt.Orientation.Horizontal)
        top.addWidget(self._build_view(with_3d))
        self.report = QtWidgets.QPlainTextEdit()
        self.report.setReadOnly(True)
        self.report.setLineWrapMode(QtWidgets.QPlainTextEdit.LineWrapMode.NoWrap)
        font = QtGui.QFontDatabase.systemFont(QtGui.QFontDatabase.SystemFont.FixedFont)
        font.setPointSizeF(max(7.0, font.pointSizeF() - 1))
        self.report.setFont(font)
        top.addWidget(self.report)
        top.setSizes([440, 320])
        right.addWidget(top)
        right.addWidget(self._build_plot())
        right.setSizes([360, 300])
        split.addWidget(right)
        split.setSizes([240, 760])
        split.setStretchFactor(1, 1)
        self._connect()
        self._updating = False
        self._camera_for: object = None  # the take whose markers the camera was aimed at
        session.subscribe(self._on_event)
        self._refresh_files()
        self._refresh_selection()

    # --- building ----------------------------------------------------------------------------
    def _build_files(self) -> QtWidgets.QWidget:
        left, lv = bare_column()
        self.file_list = QtWidgets.QListWidget()
        self.file_list.setToolTip("Del removes the selected file from the list")
        lv.addWidget(QtWidgets.QLabel("Files"))
        lv.addWidget(self.file_list, 1)
        self.add_button = QtWidgets.QPushButton("Add files…")
        self.remove_button = QtWidgets.QPushButton("Remove")
        self.remove_button.setToolTip("take the selected file off the list (Del)")
        lv.addLayout(_row(self.add_button, self.remove_button))
        self.kind_box = QtWidgets.QComboBox()
        self.kind_box.addItems(list(CLIP_KINDS))
        self.kind_box.setToolTip("the clip kind of the selected file (a new file takes the kind its name says, else this one)")
        self.direction_box = QtWidgets.QComboBox()
        self.direction_box.addItems(list(CLASSES))
        lv.addLayout(_row(QtWidgets.QLabel("kind"), self.kind_box, QtWidgets.QLabel("direction"), self.direction_box))
        self.mapping_label = QtWidgets.QLabel("no mapping: clean only")
        self.mapping_label.setWordWrap(True)
        lv.addWidget(self.mapping_label)
        self.mapping_button = QtWidgets.QPushButton("Mapping…")
        self.clear_mapping_button = QtWidgets.QPushButton("Clear mapping")
        self.clear_mapping_button.setToolTip("import without a mapping: clean only")
        lv.addLayout(_row(self.mapping_button, self.clear_mapping_button))
        self.import_button = QtWidgets.QPushButton("Import all")
        self.import_button.setToolTip("read, clean and map every file in the background")
        self.cancel_button = QtWidgets.QPushButton("Cancel")
        self.cancel_button.setToolTip("stop after the file in hand; the files done so far stay")
        self.cancel_button.setEnabled(False)
        lv.addLayout(_row(self.import_button, self.cancel_button))
        self.progress_bar = QtWidgets.QProgressBar()
        self.progress_bar.setFormat("%v / %m files")
        self.progress_bar.setVisible(False)
        lv.addWidget(self.progress_bar)
        self.save_button = QtWidgets.QPushButton("Save dataset…")
        lv.addWidget(self.save_button)
        self.message = QtWidgets.QLabel("")
        self.message.setWordWrap(True)
        self.message.setTextInteractionFlags(QtCore.Qt.TextInteractionFlag.TextSelectableByMouse)
        lv.addWidget(self.message)
        return left

    def _build_view(self, with_3d: bool) -> QtWidgets.QWidget:
        box, v = bare_column()
        self.scene = None
        if with_3d:
            from touche.ui.scene import SceneView

            self.scene = SceneView()
            v.addWidget(self.scene, 1)
        else:
            v.addWidget(QtWidgets.QLabel("(3D preview off)"), 1)
        self.frame_slider = QtWidgets.QSlider(QtCore.Qt.Orientation.Horizontal)
        self.frame_label = QtWidgets.QLabel("no mapped clip")
        v.addWidget(self.frame_slider)
        v.addWidget(self.frame_label)
        return box

    def _build_plot(self) -> QtWidgets.QWidget:
        box, v = bare_column()
        self.marker_box = QtWidgets.QComboBox()
        self.marker_box.setToolTip("the marker plotted; the bar shows its gaps by fill method")
        self.marker_box.setSizeAdjustPolicy(QtWidgets.QComboBox.SizeAdjustPolicy.AdjustToMinimumContentsLengthWithIcon)
        self.marker_box.setMinimumContentsLength(14)
        self.gap_label = QtWidgets.QLabel("")
        self.gap_label.setTextFormat(QtCore.Qt.TextFormat.RichText)
        row = _row(QtWidgets.QLabel("marker"), self.marker_box)
        row.addWidget(self.gap_label, 1)
        v.addLayout(row)
        self.plot = pg.PlotWidget()
        self.plot.setBackground(BACKGROUND)
        item = self.plot.getPlotItem()
        item.showGrid(x=True, y=True, alpha=0.2)
        item.setMenuEnabled(False)
        item.setLabel("bottom", "time", units="s")
        item.setLabel("left", "position", units="m")
        self.plot.setTitle(
            "  ".join(f"<span style='color:#{r:02x}{g:02x}{b:02x}'>{a}</span>" for a, (r, g, b) in zip("xyz", AXIS_COLORS))
            + "  <span style='color:#aab'>pale: recorded · line: cleaned</span>", size="8pt")
        self.bands = GapBands()
        self.bands.setZValue(-10)  # under the curves
        self.plot.addItem(self.bands, ignoreBounds=True)
        self.before_curves, self.after_curves = [], []
        for k in range(3):
            # before: a broad pale band (its breaks are the gaps); after: a thin line on top
            before = self.plot.plot(pen=pg.mkPen((*AXIS_COLORS[k], 90), width=6))
            after = self.plot.plot(pen=pg.mkPen(AXIS_COLORS[k], width=1.5))
            for c in (before, after):
                c.setDownsampling(auto=True, method="peak")
                c.setClipToView(True)
            self.before_curves.append(before)
            self.after_curves.append(after)
        self.cursor = pg.InfiniteLine(angle=90, movable=False, pen=pg.mkPen((200, 200, 210, 150), width=1))
        self.plot.addItem(self.cursor, ignoreBounds=True)
        v.addWidget(self.plot, 1)
        return box

    def _connect(self) -> None:
        s = self.session
        self.file_list.currentRowChanged.connect(self._on_row)
        self.marker_box.currentIndexChanged.connect(self._on_marker)
        self.kind_box.currentTextChanged.connect(self._on_kind)
        self.direction_box.currentIndexChanged.connect(self._on_direction)
        self.frame_slider.valueChanged.connect(s.set_frame)
        self.add_button.clicked.connect(self._ask_files)
        self.remove_button.clicked.connect(self._remove_current)
        self.mapping_button.clicked.connect(self._ask_mapping)
        self.clear_mapping_button.clicked.connect(s.clear_mapping)
        self.import_button.clicked.connect(self._run_all)
        self.cancel_button.clicked.connect(s.cancel)
        self.save_button.clicked.connect(self._ask_save)
        self.file_list.installEventFilter(self)  # Del / Backspace remove the selected file
        self.poll_timer = QtCore.QTimer(self)
        self.poll_timer.setInterval(50)
        self.poll_timer.timeout.connect(s.poll)

    def eventFilter(self, obj: QtCore.QObject, event: QtCore.QEvent) -> bool:
        if (obj is self.file_list and event.type() == QtCore.QEvent.Type.KeyPress
                and event.key() in (QtCore.Qt.Key.Key_Delete, QtCore.Qt.Key.Key_Backspace)):
            self._remove_current()
            return True
        return super().eventFilter(obj, event)

    # --- session events ------------------------------------------------------------------
    def _on_event(self, event: str) -> None:
        if event == "files":
            self._refresh_files()
        elif event in ("result", "selection"):
            self._refresh_selection()
        elif event == "frame":
            self._refresh_frame()
        elif event == "error":
            self._say(self.session.last_error, style=ERROR_STYLE)
        elif event == "warning":
            self._say(self.session.last_warning, style=WARNING_STYLE)
        elif event in ("progress", "running"):
            self._refresh_progress()

    def _say(self, text: str, *, error: bool = False, style: str = "") -> None:
        """A message under the actions: errors in red, warnings in amber, the rest plain."""
        self.message.setStyleSheet(ERROR_STYLE if error else style)
        self.message.setText(text)

    def _refresh_progress(self) -> None:
        s = self.session
        done, total, name = s.progress
        running = s.running
        self.progress_bar.setVisible(running or 0 < done < total)
        self.progress_bar.setRange(0, max(total, 1))
        self.progress_bar.setValue(done)
        self.cancel_button.setEnabled(running)
        for b in (self.import_button, self.mapping_button, self.clear_mapping_button):
            b.setEnabled(not running)
        self.clear_mapping_button.setEnabled(not running and s.options.mapping is not None)
        if running:
            self.poll_timer.start()
            self.statusMessage.emit(f"importing {name} ({done + 1}/{total})" if name else f"imported {done}/{total}", 0)
        else:
            self.poll_timer.stop()
            self.statusMessage.emit(f"imported {done} of {total} files", 5000)
        self.stateChanged.emit()

    def _refresh_files(self) -> None:
        self._updating = True
        s = self.session
        self.file_list.clear()
        for i, take in enumerate(s.takes):
            status = s.status(i)
            item = QtWidgets.QListWidgetItem(f"{take.path.name}\n    {take.kind} · {status}")
            item.setToolTip(f"{take.path}\n{s.mapping_problem(i) or status}")
            if status == "error":
                item.setForeground(QtGui.QColor(224, 112, 96))
            elif status == "cleaned, not mapped":
                item.setForeground(QtGui.QColor(200, 150, 40))
            self.file_list.addItem(item)
        self._show_current()
        self.remove_button.setEnabled(s.current is not None)
        m = s.options.mapping
        self.mapping_label.setText(f"mapping: {Path(m.path).name or m.name}" if m else "no mapping: clean only")
        self.mapping_label.setToolTip(f"{m.name}\n{m.path}" if m else "")
        self.clear_mapping_button.setEnabled(m is not None and not s.running)
        self.save_button.setEnabled(s.has_clips())
        self._updating = False

    def _show_current(self) -> None:
        """The file list's row and the kind and direction boxes follow the session's take."""
        s = self.session
        if s.current is not None:
            self.file_list.setCurrentRow(s.current)
            take = s.takes[s.current]
            self.kind_box.setCurrentText(take.kind)
            self.direction_box.setCurrentIndex(take.direction)

    def _refresh_selection(self) -> None:
        s = self.session
        self._updating = True
        self._show_current()
        self.report.setPlainText(s.report_text())
        labels = s.marker_labels()
        summaries = s.fill_summaries()
        self.marker_box.clear()
        for lab in labels:
            summary = summaries.get(lab, {})
            self.marker_box.addItem(fill_icon(summary), lab)
            tip = ", ".join(f"{method_name(k)} {n} fr" for k, n in summary.items()) or "no gaps"
            self.marker_box.setItemData(self.marker_box.count() - 1, tip, QtCore.Qt.ItemDataRole.ToolTipRole)
        if s.marker in labels:
            self.marker_box.setCurrentIndex(labels.index(s.marker))
        self.marker_box.setEnabled(bool(labels))
        n = s.n_frames()
        self.frame_slider.setRange(0, max(n - 1, 0))
        self.frame_slider.setEnabled(n > 0)
        self.frame_slider.setValue(s.frame)
        self._updating = False
        self._refresh_plot()
        self._refresh_frame()

    def _refresh_plot(self) -> None:
        s = self.session
        traj = s.trajectory()
        for k in range(3):
            if traj is None:
                self.before_curves[k].setData([], [])
                self.after_curves[k].setData([], [])
                continue
            (tb, before), (ta, after) = traj
            self.before_curves[k].setData(tb, before[:, k], connect="finite")
            self.after_curves[k].setData(ta, after[:, k], connect="finite")
        gaps = s.gaps()
        self.bands.set_bands([(t0, t1, method or "open") for t0, t1, method in gaps])
        self.gap_label.setText(self._gap_text(gaps))
        self.plot.getPlotItem().enableAutoRange()

    @staticmethod
    def _gap_text(gaps: list[tuple[float, float, str | None]]) -> str:
        if not gaps:
            return "<span style='color:#889'>no gaps</span>"
        count: dict[str, int] = {}
        for _, _, method in gaps:
            count[method or "open"] = count.get(method or "open", 0) + 1
        parts = [f"<span style='color:#{r:02x}{g:02x}{b:02x}'>■</span> {method_name(k)} {count[k]}"
                 for k, (r, g, b) in FILL_COLORS.items() if k in count]
        return f"{len(gaps)} gap{'s' if len(gaps) > 1 else ''}: " + "  ".join(parts)

    def _refresh_frame(self) -> None:
        s = self.session
        n = s.n_frames()
        if n == 0:
            self.frame_label.setText("no mapped clip (choose a mapping and import)")
            self.cursor.setVisible(False)
            if self.scene is not None:
                self.scene.clear()
                self.scene.set_legend(None)
                self._camera_for = None
            return
        fps = s.frame_rate()
        mapped = s.result().clip is not None
        where = "mapped clip, markers beside it" if mapped else "cleaned markers only (no mapping)"
        self.frame_label.setText(f"frame {s.frame + 1} / {n}  ({s.frame / fps:.2f} s) · {where}")
        d = s.display()
        self.cursor.setVisible(True)
        self.cursor.setValue(s.frame / fps + (d.offset / d.raw.rate if d is not None else 0.0))  # the plot's raw time
        if not self._updating and self.frame_slider.value() != s.frame:
            self.frame_slider.setValue(s.frame)
        if self.scene is not None:
            self._draw_scene()

    def _draw_scene(self) -> None:
        s, scene = self.session, self.scene
        frame = s.skeleton_frame()
        if frame is not None:
            pos, parents, sword, opp = frame
            scene.show_skeleton(np.asarray(pos), parents, sword=sword, opponent_sword=opp)
        else:
            scene.clear("character")
        markers, d = s.markers_frame(), s.display()
        if markers is None or d is None:
            for layer in ("raw markers", "filled markers", "selected marker"):
                scene.clear(layer)
            scene.set_legend(None)
            return
        points, states = markers
        scene.show_markers(np.where((states == RECORDED)[:, None], points, np.nan), layer="raw markers")
        colors = np.zeros((len(states), 4))
        for k, method in enumerate(FILL_METHODS):
            colors[states == 2 + k] = rgba(FILL_COLORS[method])
        scene.show_markers(np.where((states >= 2)[:, None], points, np.nan), colors, layer="filled markers", size=8.0)
        labels = s.marker_labels()
        selected = points[[labels.index(s.marker)]] if s.marker in labels else None
        scene.show_markers(selected, np.array([SELECTED_COLOR]), layer="selected marker", size=15.0)
        if self._camera_for is not d:  # a new take: look at where its markers are
            self._camera_for = d
            c = d.center()
            scene.set_camera(center=(float(c[0]), 1.0, float(c[2])))
            scene.set_legend((("recorded", rgba(RECORDED_COLOR)),
                              *((method_name(k), rgba(FILL_COLORS[k])) for k in d.methods()),
                              ("selected", SELECTED_COLOR)))

    # --- user input ----------------------------------------------------------------------
    def _on_row(self, row: int) -> None:
        if not self._updating and row >= 0 and row != self.session.current:
            self.session.select(row)

    def _on_kind(self, kind: str) -> None:
        if not self._updating and self.session.current is not None:
            self.session.set_take(self.session.current, kind=kind)

    def _on_direction(self, index: int) -> None:
        if not self._updating and self.session.current is not None and index >= 0:
            self.session.set_take(self.session.current, direction=index)

    def _on_marker(self, index: int) -> None:
        if not self._updating and index >= 0:
            self.session.select_marker(self.marker_box.itemText(index))

    def _remove_current(self) -> None:
        if self.session.current is not None:
            self.session.remove(self.session.current)

    def _ask_files(self) -> None:
        paths, _ = QtWidgets.QFileDialog.getOpenFileNames(self, "Add motion capture files", "", FILE_FILTER)
        if paths:
            self.session.add_files(paths, kind=self.kind_box.currentText())

    # --- what the shell asks ---------------------------------------------------------------
    def open_file(self, path: str | os.PathLike) -> None:
        """File > Open of a mocap file adds it to the list."""
        self.session.add_files([path], kind=self.kind_box.currentText())

    def is_modified(self) -> bool:
        return not self.session.saved

    def save_as_filter(self) -> str:
        return "Mocap datasets (*.h5)" if self.session.has_clips() else ""

    def save_as(self, path: str | os.PathLike) -> bool:
        try:
            n = self.session.save(path)
        except (ToucheError, OSError) as e:
            self.errorRaised.emit(str(e))
            return False
        self._say(f"{n} clips saved to {path}", error=False)
        self.stateChanged.emit()
        return True

    def busy_reason(self) -> str:
        done, total, _ = self.session.progress
        return f"An import is running ({done}/{total} files)" if self.session.running else ""

    def stop_work(self) -> None:
        self.session.cancel()

    def shutdown(self) -> None:
        self.poll_timer.stop()
        self.session.close()

    def _ask_mapping(self) -> None:
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, "Choose a mapping", "", "Mapping (*.json)")
        if path:
            self.session.set_mapping(path)

    def _run_all(self) -> None:
        self._say("")
        try:
            self.session.start()
        except ToucheError as e:
            self.errorRaised.emit(str(e))

    def _ask_save(self) -> None:
        path, _ = QtWidgets.QFileDialog.getSaveFileName(self, "Save mocap dataset", "mocap.h5", "HDF5 (*.h5)")
        if path:
            self.save_as(path)


def _row(*widgets: QtWidgets.QWidget) -> QtWidgets.QHBoxLayout:
    row = QtWidgets.QHBoxLayout()
    for w in widgets:
        row.addWidget(w)
    return row
