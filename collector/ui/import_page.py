"""``ImportPage``: the view of :class:`collector.mocap.import_session.ImportSession`.

Left: the file list (status per file) and the actions. Middle: the report of the selected file
and one marker's trajectory before (a broad pale band, broken at gaps) and after cleaning (a
thin line), X/Y/Z in metres,
Y up. Right: a 3D preview of the mapped skeleton (``touche.ui.scene.SceneView``) with a frame
slider. The page only reads the session and forwards user input to it.
"""

from __future__ import annotations

import os

import numpy as np
import pyqtgraph as pg
from PySide6 import QtCore, QtWidgets

from collector.mocap.import_session import ImportSession
from touche import ToucheError
from touche.data.schema import CLASSES, CLIP_KINDS
from touche.ui.page import Page

AXIS_COLORS = ((230, 90, 80), (90, 200, 110), (90, 140, 240))
FILE_FILTER = "Motion capture (*.c3d *.C3D *.csv *.bvh);;All files (*)"


class ImportPage(Page):
    def __init__(self, session: ImportSession, parent: QtWidgets.QWidget | None = None, *, with_3d: bool = True) -> None:
        super().__init__(parent)
        self.session = session
        root = QtWidgets.QHBoxLayout(self)
        split = QtWidgets.QSplitter(QtCore.Qt.Orientation.Horizontal)
        root.addWidget(split)

        # left: files and actions
        left = QtWidgets.QWidget()
        lv = QtWidgets.QVBoxLayout(left)
        self.file_list = QtWidgets.QListWidget()
        lv.addWidget(QtWidgets.QLabel("Files"))
        lv.addWidget(self.file_list, 1)
        row = QtWidgets.QHBoxLayout()
        self.kind_box = QtWidgets.QComboBox()
        self.kind_box.addItems(list(CLIP_KINDS))
        self.direction_box = QtWidgets.QComboBox()
        self.direction_box.addItems(list(CLASSES))
        row.addWidget(QtWidgets.QLabel("kind"))
        row.addWidget(self.kind_box)
        row.addWidget(QtWidgets.QLabel("direction"))
        row.addWidget(self.direction_box)
        lv.addLayout(row)
        self.add_button = QtWidgets.QPushButton("Add files…")
        self.mapping_button = QtWidgets.QPushButton("Mapping…")
        self.mapping_label = QtWidgets.QLabel("no mapping: clean only")
        self.mapping_label.setWordWrap(True)
        self.import_button = QtWidgets.QPushButton("Import all")
        self.import_button.setToolTip("read, clean and map every file in the background")
        self.cancel_button = QtWidgets.QPushButton("Cancel import")
        self.cancel_button.setToolTip("stop after the file in hand; the files done so far stay")
        self.cancel_button.setEnabled(False)
        self.progress_bar = QtWidgets.QProgressBar()
        self.progress_bar.setFormat("%v / %m files")
        self.progress_bar.setVisible(False)
        self.save_button = QtWidgets.QPushButton("Save dataset…")
        for w in (self.add_button, self.mapping_button, self.mapping_label, self.import_button, self.cancel_button,
                  self.progress_bar, self.save_button):
            lv.addWidget(w)
        self.message = QtWidgets.QLabel("")
        self.message.setWordWrap(True)
        lv.addWidget(self.message)
        split.addWidget(left)

        # middle: report and trajectory
        mid = QtWidgets.QWidget()
        mv = QtWidgets.QVBoxLayout(mid)
        self.report = QtWidgets.QPlainTextEdit()
        self.report.setReadOnly(True)
        self.report.setLineWrapMode(QtWidgets.QPlainTextEdit.LineWrapMode.NoWrap)
        mv.addWidget(self.report, 2)
        mrow = QtWidgets.QHBoxLayout()
        mrow.addWidget(QtWidgets.QLabel("marker"))
        self.marker_box = QtWidgets.QComboBox()
        mrow.addWidget(self.marker_box, 1)
        mv.addLayout(mrow)
        self.plot = pg.PlotWidget()
        self.plot.setLabel("bottom", "time", units="s")
        self.plot.setLabel("left", "position", units="m")
        self.plot.addLegend(offset=(5, 5))
        self.before_curves = []
        self.after_curves = []
        for k, name in enumerate("XYZ"):
            # before: a broad pale band (its breaks are the gaps); after: a thin line on top
            before = self.plot.plot(pen=pg.mkPen((*AXIS_COLORS[k], 90), width=6), name=f"{name} before")
            after = self.plot.plot(pen=pg.mkPen(AXIS_COLORS[k], width=1.5), name=f"{name} after")
            for c in (before, after):
                c.setDownsampling(auto=True, method="peak")
                c.setClipToView(True)
            self.before_curves.append(before)
            self.after_curves.append(after)
        mv.addWidget(self.plot, 3)
        split.addWidget(mid)

        # right: 3D preview
        right = QtWidgets.QWidget()
        rv = QtWidgets.QVBoxLayout(right)
        self.scene = None
        if with_3d:
            from touche.ui.scene import SceneView

            self.scene = SceneView()
            rv.addWidget(self.scene, 1)
        else:
            rv.addWidget(QtWidgets.QLabel("(3D preview off)"), 1)
        self.frame_slider = QtWidgets.QSlider(QtCore.Qt.Orientation.Horizontal)
        self.frame_label = QtWidgets.QLabel("no mapped clip")
        rv.addWidget(self.frame_slider)
        rv.addWidget(self.frame_label)
        split.addWidget(right)
        split.setSizes([260, 600, 520])

        # user input -> session
        self.file_list.currentRowChanged.connect(self._on_row)
        self.marker_box.currentTextChanged.connect(self._on_marker)
        self.kind_box.currentTextChanged.connect(self._on_kind)
        self.direction_box.currentIndexChanged.connect(self._on_direction)
        self.frame_slider.valueChanged.connect(self.session.set_frame)
        self.add_button.clicked.connect(self._ask_files)
        self.mapping_button.clicked.connect(self._ask_mapping)
        self.import_button.clicked.connect(self._run_all)
        self.cancel_button.clicked.connect(self.session.cancel)
        self.save_button.clicked.connect(self._ask_save)
        self.poll_timer = QtCore.QTimer(self)
        self.poll_timer.setInterval(50)
        self.poll_timer.timeout.connect(self.session.poll)
        self._updating = False
        session.subscribe(self._on_event)
        self._refresh_files()
        self._refresh_selection()

    # --- session events ------------------------------------------------------------------
    def _on_event(self, event: str) -> None:
        if event == "files":
            self._refresh_files()
        elif event in ("result", "selection"):
            self._refresh_selection()
        elif event == "frame":
            self._refresh_frame()
        elif event == "error":
            self._say(self.session.last_error, error=True)
        elif event in ("progress", "running"):
            self._refresh_progress()

    def _say(self, text: str, *, error: bool = False) -> None:
        self.message.setStyleSheet("color: #e07060;" if error else "")
        self.message.setText(text)

    def _refresh_progress(self) -> None:
        s = self.session
        done, total, name = s.progress
        running = s.running
        self.progress_bar.setVisible(running or 0 < done < total)
        self.progress_bar.setRange(0, max(total, 1))
        self.progress_bar.setValue(done)
        self.cancel_button.setEnabled(running)
        self.import_button.setEnabled(not running)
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
            self.file_list.addItem(f"{take.path.name}  [{take.kind}] — {s.status(i)}")
        if s.current is not None:
            self.file_list.setCurrentRow(s.current)
            take = s.takes[s.current]
            self.kind_box.setCurrentText(take.kind)
            self.direction_box.setCurrentIndex(take.direction)
        m = s.options.mapping
        self.mapping_label.setText(f"mapping: {m.name or m.path}" if m else "no mapping: clean only")
        self.save_button.setEnabled(s.has_clips())
        self._updating = False

    def _refresh_selection(self) -> None:
        s = self.session
        self._updating = True
        self.report.setPlainText(s.report_text())
        labels = s.marker_labels()
        self.marker_box.clear()
        self.marker_box.addItems(labels)
        if s.marker in labels:
            self.marker_box.setCurrentText(s.marker)
        self.marker_box.setEnabled(bool(labels))
        n = s.n_frames()
        self.frame_slider.setRange(0, max(n - 1, 0))
        self.frame_slider.setEnabled(n > 0)
        self.frame_slider.setValue(s.frame)
        self._updating = False
        self._refresh_plot()
        self._refresh_frame()

    def _refresh_plot(self) -> None:
        traj = self.session.trajectory()
        for k in range(3):
            if traj is None:
                self.before_curves[k].setData([], [])
                self.after_curves[k].setData([], [])
                continue
            (tb, before), (ta, after) = traj
            self.before_curves[k].setData(tb, before[:, k], connect="finite")
            self.after_curves[k].setData(ta, after[:, k], connect="finite")

    def _refresh_frame(self) -> None:
        s = self.session
        n = s.n_frames()
        if n == 0:
            self.frame_label.setText("no mapped clip (choose a mapping and import)")
            if self.scene is not None:
                self.scene.clear()
            return
        fps = s.result().clip.fps
        self.frame_label.setText(f"frame {s.frame + 1} / {n}  ({s.frame / fps:.2f} s)")
        if not self._updating and self.frame_slider.value() != s.frame:
            self.frame_slider.setValue(s.frame)
        frame = s.skeleton_frame()
        if self.scene is not None and frame is not None:
            pos, parents, sword, opp = frame
            self.scene.show_skeleton(np.asarray(pos), parents, sword=sword, opponent_sword=opp)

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

    def _on_marker(self, label: str) -> None:
        if not self._updating and label:
            self.session.select_marker(label)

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
        self._say(f"{n} clips saved to {path}")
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
