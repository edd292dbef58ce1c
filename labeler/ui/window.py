"""``LabelerWindow``: browse, play, edit and quality-check a gestures or mocap file.

A view over the Qt-free models: ``EditSession`` (edits, undo, save), ``BrowserModel`` (the
list and its filters) and ``TimelineModel`` (view, playhead, playback). The 3D view is the
shared ``touche.ui.scene.SceneView``; the timeline rows are ``touche.ui.timeline`` widgets.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
from PySide6 import QtCore, QtGui, QtWidgets

from labeler.browser import BrowserModel
from labeler.edits import BAD, EditSession
from labeler.qa import run_qa_session
from labeler.timeline import TimelineModel
from labeler.ui.panels import BrowserView, HelpOverlay, QAPanel
from labeler.ui.video import VideoPane
from labeler.video import video_index
from touche import ToucheError
from touche.data import CLASSES, SegmentFlag
from touche.geometry import blade_from_controller
from touche.ui.timeline import TimelineView

SPEEDS = (0.125, 0.25, 0.5, 1.0, 2.0, 4.0)


class LabelerWindow(QtWidgets.QMainWindow):
    def __init__(self, path: str | os.PathLike | None = None, *, with_3d: bool = True,
                 ask_on_close: bool = True) -> None:
        super().__init__()
        self.setWindowTitle("Touché Labeler")
        self.resize(1400, 900)
        self.ask_on_close = ask_on_close
        self.session: EditSession | None = None
        self.browser: BrowserModel | None = None
        self.model: TimelineModel | None = None
        self.timeline: TimelineView | None = None
        self.stream: str | None = None
        self.current_class = 1
        self._last_tick = time.monotonic()

        # centre: 3D + video on top, the timeline below
        central = QtWidgets.QWidget()
        self.setCentralWidget(central)
        self._central_layout = QtWidgets.QVBoxLayout(central)
        self._central_layout.setContentsMargins(2, 2, 2, 2)
        self.splitter = QtWidgets.QSplitter(QtCore.Qt.Orientation.Vertical)
        self._central_layout.addWidget(self.splitter)
        top = QtWidgets.QSplitter(QtCore.Qt.Orientation.Horizontal)
        if with_3d:
            from touche.ui.scene import SceneView

            self.scene = SceneView()
        else:
            self.scene = None
        self.scene_widget = self.scene or QtWidgets.QLabel("3D view off")
        self.scene_widget.setMinimumSize(320, 240)
        top.addWidget(self.scene_widget)
        self.video = VideoPane()
        top.addWidget(self.video)
        top.setSizes([700, 300])
        self.splitter.addWidget(top)
        self._timeline_holder = QtWidgets.QWidget()
        QtWidgets.QVBoxLayout(self._timeline_holder).setContentsMargins(0, 0, 0, 0)
        self.splitter.addWidget(self._timeline_holder)
        self.splitter.setSizes([380, 520])
        self._build_transport()

        # docks: browser left, QA right
        self.browser_dock = QtWidgets.QDockWidget("Streams", self)
        self.browser_dock.setObjectName("browser")
        self.addDockWidget(QtCore.Qt.DockWidgetArea.LeftDockWidgetArea, self.browser_dock)
        self.qa = QAPanel()
        self.qa.jump.connect(self.jump_to)
        self.qa.runRequested.connect(self.run_qa)
        qa_dock = QtWidgets.QDockWidget("Quality checks", self)
        qa_dock.setObjectName("qa")
        qa_dock.setWidget(self.qa)
        self.addDockWidget(QtCore.Qt.DockWidgetArea.RightDockWidgetArea, qa_dock)
        self.help = HelpOverlay(self)
        self._build_actions()

        self.play_timer = QtCore.QTimer(self)
        self.play_timer.setInterval(15)
        self.play_timer.timeout.connect(self._tick)
        self.fill_timer = QtCore.QTimer(self)
        self.fill_timer.setInterval(0)
        self.fill_timer.timeout.connect(self._fill)
        self.statusBar().showMessage("open a gestures or mocap file (Ctrl+O); F1 lists the shortcuts")
        if path is not None:
            self.open_file(path)

    # --- building ------------------------------------------------------------------------
    def _build_transport(self) -> None:
        bar = QtWidgets.QHBoxLayout()
        self.play_button = QtWidgets.QPushButton("Play")
        self.play_button.clicked.connect(self.toggle_play)
        back = QtWidgets.QPushButton("◀ frame")
        back.clicked.connect(lambda: self._step(-1))
        fwd = QtWidgets.QPushButton("frame ▶")
        fwd.clicked.connect(lambda: self._step(1))
        self.speed = QtWidgets.QComboBox()
        self.speed.addItems([f"{s:g}×" for s in SPEEDS])
        self.speed.setCurrentIndex(SPEEDS.index(1.0))
        self.speed.currentIndexChanged.connect(lambda i: self.model and self.model.set_speed(SPEEDS[i]))
        self.loop = QtWidgets.QCheckBox("loop")
        self.loop.toggled.connect(lambda on: self.model and self.model.set_loop(on))
        self.position = QtWidgets.QLabel("")
        self.class_label = QtWidgets.QLabel("")
        for w in (self.play_button, back, fwd, QtWidgets.QLabel("speed"), self.speed, self.loop):
            bar.addWidget(w)
        bar.addStretch(1)
        bar.addWidget(self.class_label)
        bar.addWidget(self.position)
        self._central_layout.addLayout(bar)

    def _act(self, text: str, keys, slot, menu: QtWidgets.QMenu | None = None) -> QtGui.QAction:
        a = QtGui.QAction(text, self)
        if keys:
            a.setShortcuts([QtGui.QKeySequence(k) for k in (keys if isinstance(keys, (list, tuple)) else [keys])])
        a.setShortcutContext(QtCore.Qt.ShortcutContext.WindowShortcut)
        a.triggered.connect(slot)
        self.addAction(a)
        if menu is not None:
            menu.addAction(a)
        return a

    def _build_actions(self) -> None:
        mb = self.menuBar()
        f = mb.addMenu("&File")
        self._act("&Open…", "Ctrl+O", self.ask_open, f)
        self._act("&Save", "Ctrl+S", self.save, f)
        f.addSeparator()
        self._act("&Quit", "Ctrl+Q", self.close, f)
        e = mb.addMenu("&Edit")
        self.undo_action = self._act("&Undo", "Ctrl+Z", self.undo, e)
        self.redo_action = self._act("&Redo", ["Ctrl+Shift+Z", "Ctrl+Y"], self.redo, e)
        e.addSeparator()
        self._act("Split at playhead", "S", self.split, e)
        self._act("Merge with next", "M", self.merge, e)
        self._act("Delete segment", ["Delete", "Backspace"], self.delete, e)
        self._act("Mark segment bad", "B", self.toggle_segment_bad, e)
        self._act("Mark stream bad", "Shift+B", self.toggle_stream_bad, e)
        self._act("Re-derive progress", "R", self.derive_progress, e)
        self._act("Trim to visible range", "T", self.trim_to_view, e)
        for c in range(1, len(CLASSES)):
            self._act(f"Class {CLASSES[c]}", str(c), lambda _=False, c=c: self.set_class(c), e)
        v = mb.addMenu("&View")
        self._act("Play / pause", "Space", self.toggle_play, v)
        self._act("Previous frame", "Left", lambda: self._step(-1), v)
        self._act("Next frame", "Right", lambda: self._step(1), v)
        self._act("Back one second", "Shift+Left", lambda: self._step(-90, seconds=1.0), v)
        self._act("Forward one second", "Shift+Right", lambda: self._step(90, seconds=1.0), v)
        self._act("Start", "Home", lambda: self.model and self.model.set_playhead(0), v)
        self._act("End", "End", lambda: self.model and self.model.set_playhead(self.model.n_frames - 1), v)
        self._act("Previous segment", ["Alt+Left", "Shift+Tab"], lambda: self.model and self.model.select_next(-1), v)
        self._act("Next segment", ["Alt+Right", "Tab"], lambda: self.model and self.model.select_next(1), v)
        self._act("Slower", "[", lambda: self._speed_step(-1), v)
        self._act("Faster", "]", lambda: self._speed_step(1), v)
        self._act("Loop", "L", self.loop.toggle, v)
        self._act("Zoom in", ["+", "="], lambda: self.model and self.model.zoom(1.5, self.model.playhead / self.model.fps), v)
        self._act("Zoom out", "-", lambda: self.model and self.model.zoom(1 / 1.5, self.model.playhead / self.model.fps), v)
        self._act("Show all", "0", lambda: self.model and self.model.show_all(), v)
        self._act("Scroll back", "PgUp", lambda: self.model and self.model.scroll(-0.5), v)
        self._act("Scroll forward", "PgDown", lambda: self.model and self.model.scroll(0.5), v)
        self._act("Next QA finding", "Q", lambda: self.qa.step(1), v)
        self._act("Previous QA finding", "Shift+Q", lambda: self.qa.step(-1), v)
        self._act("Keyboard shortcuts", ["F1", "?", "Shift+?"], self.help.toggle, v)
        self._update_history()

    # --- files and streams ---------------------------------------------------------------
    def ask_open(self) -> None:
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, "Open a Touché dataset", "", "Touché datasets (*.h5)")
        if path:
            self.open_file(path)

    def open_file(self, path: str | os.PathLike) -> None:
        session = EditSession(path)  # raises a one-line DatasetError on a bad file
        if self.session is not None:
            self.session.close()
        self.session = session
        session.subscribe(self._on_session)
        self.browser = BrowserModel(session)
        view = BrowserView(self.browser)
        view.streamActivated.connect(self.open_stream)
        self.browser_view = view
        self.browser_dock.setWidget(view)
        self.setWindowTitle(f"Touché Labeler: {Path(path).name} ({session.kind})")
        names = session.names()
        if names:
            self.open_stream(names[0])

    def open_stream(self, name: str) -> None:
        assert self.session is not None
        self.stream = name
        if self.model is not None:
            self.model.close()
        self.model = TimelineModel(self.session, name)
        self.model.set_speed(SPEEDS[self.speed.currentIndex()])
        self.model.set_loop(self.loop.isChecked())
        self.model.subscribe(self._on_model)
        layout = self._timeline_holder.layout()
        if self.timeline is not None:
            layout.removeWidget(self.timeline)
            self.timeline.deleteLater()
        classes = CLASSES if self.session.kind == "gestures" else ("clip",)
        self.timeline = TimelineView(self.model, classes, show_progress=self.session.kind == "gestures")
        layout.addWidget(self.timeline)
        lt = self.timeline.labels
        lt.boundaryMoved.connect(lambda i, side, f: self._edit(self.session.move_boundary, name, i, side,
                                                               self.clamp_boundary(i, side, f)))
        lt.segmentDrawn.connect(lambda a, z: self._edit(self.session.add_segment, name, a, z, self.current_class))
        lt.segmentClicked.connect(lambda i: self.model.select(i, jump=False))
        lt.playheadMoved.connect(lambda f: self.model.set_playhead(f, follow=False))
        lt.menuRequested.connect(self._segment_menu)
        if self.timeline.progress is not None:
            self.timeline.progress.progressDragged.connect(lambda f, v: self._edit(self.session.edit_progress, name, f, v))
        self.video.set_video(video_index(self.session, name))
        self.timeline.redraw()
        self._show_frame()
        self.fill_timer.start()

    # --- model events --------------------------------------------------------------------
    def _on_session(self, what: str, stream: str | None) -> None:
        if what == "history":
            self._update_history()
        elif what == "saved" and self.stream and self.session and self.stream not in self.session.names():
            self.stream = None

    def _on_model(self, what: str) -> None:
        if what in ("playhead", "data", "selection"):
            self._show_frame()
        elif what == "playback" and self.model is not None:
            self.play_button.setText("Pause" if self.model.playing else "Play")
            if self.model.playing:
                self._last_tick = time.monotonic()
                self.play_timer.start()
            else:
                self.play_timer.stop()
        elif what == "view":
            self.fill_timer.start()

    def _update_history(self) -> None:
        s = self.session
        self.undo_action.setEnabled(bool(s and s.can_undo))
        self.redo_action.setEnabled(bool(s and s.can_redo))
        dirty = " (unsaved)" if s is not None and s.dirty else ""
        title = self.windowTitle().split(" (unsaved)")[0]
        self.setWindowTitle(title + dirty)

    def _show_frame(self) -> None:
        m, s = self.model, self.session
        if m is None or s is None or m.n_frames == 0:
            return
        f = m.playhead
        t = float(s.read(self.stream, "t", f, f + 1)[0])
        seg = m.selected
        cls = ""
        if s.kind == "gestures":
            i = s.segment_at(self.stream, f)
            cls = CLASSES[int(s.segments(self.stream)["label"][i])] if i >= 0 else "none"
            _, prog = s.labels(self.stream, f, f + 1)
            cls = f"{cls} {prog[0]:.2f}"
        self.position.setText(f"frame {f} / {m.n_frames}   t {t:8.3f} s   {cls}   "
                              f"{'selected ' + str(seg) if seg >= 0 else ''}")
        self.class_label.setText(f"new segments: {CLASSES[self.current_class]}")
        if self.scene is not None:
            if s.kind == "gestures":
                head, left, right = (s.read(self.stream, d, f, f + 1)[0] for d in ("head", "left", "right"))
                tracked = tuple(bool(v) for v in s.read(self.stream, "tracked", f, f + 1)[0])
                st = s.state(self.stream)
                upper = left if st.attrs.get("handedness") == "left" else right
                blade = blade_from_controller(upper, float(st.attrs.get("blade_m", 1.0) or 1.0))
                self.scene.show_devices(head, left, right, blade=blade, tracked=tracked)
            else:
                pos = s.read(self.stream, "joint_pos", f, f + 1)[0]
                sword = s.read(self.stream, "sword", f, f + 1)[0]
                opp = s.read(self.stream, "opponent_sword", f, f + 1)[0]
                self.scene.show_skeleton(pos, s.dataset.skeleton.parents, sword=sword, opponent_sword=opp)
        self.video.show_time(t)

    def _tick(self) -> None:
        now = time.monotonic()
        if self.model is not None:
            self.model.advance(now - self._last_tick)
        self._last_tick = now

    def _fill(self) -> None:
        """Idle work: summarise a few more blocks; redraw now and then while zoomed out."""
        if self.model is None or self.model.fill_overview(4) == 0:
            self.fill_timer.stop()
            if self.timeline is not None:
                self.timeline.redraw()
            return
        self._fill_ticks = getattr(self, "_fill_ticks", 0) + 1
        if self._fill_ticks % 25 == 0 and self.model.x1 - self.model.x0 > 300 and self.timeline is not None:
            self.timeline.redraw()

    # --- commands ------------------------------------------------------------------------
    def _edit(self, fn, *args) -> None:
        try:
            edit = fn(*args)
        except ToucheError as e:
            self.statusBar().showMessage(str(e), 6000)
            return
        self.statusBar().showMessage(f"{edit.text}", 3000)

    def _selected(self) -> int:
        if self.model is None:
            return -1
        if self.model.selected < 0:
            self.statusBar().showMessage("select a segment first (click it, or Tab)", 3000)
        return self.model.selected

    def clamp_boundary(self, index: int, side: str, frame: int) -> int:
        """A dragged boundary stops at the neighbouring segment and keeps its segment one frame long."""
        seg = self.session.segments(self.stream)
        if side == "start":
            lo = int(seg["stop"][index - 1]) if index > 0 else 0
            hi = int(seg["stop"][index]) - 1
        else:
            lo = int(seg["start"][index]) + 1
            hi = int(seg["start"][index + 1]) if index + 1 < len(seg) else self.model.n_frames
        return int(np.clip(frame, lo, hi))

    def segment_menu(self, index: int, frame: int) -> QtWidgets.QMenu:
        """The label track's context menu for segment ``index`` (-1: empty ground) at ``frame``."""
        menu = QtWidgets.QMenu(self)
        s, name = self.session, self.stream
        if index >= 0 and s.kind == "gestures":
            self.model.select(index, jump=False)
            classes = menu.addMenu("Class")
            for c in range(1, len(CLASSES)):
                a = classes.addAction(CLASSES[c], lambda c=c: self._edit(s.set_class, name, index, c))
                a.setCheckable(True)
                a.setChecked(int(s.segments(name)["label"][index]) == c)
            menu.addAction("Split here", lambda: self._edit(s.split, name, index, frame))
            menu.addAction("Merge with next", lambda: self._edit(s.merge, name, index))
            menu.addAction("Delete", lambda: self._edit(s.delete, name, index))
            bad = bool(int(s.segments(name)["flags"][index]) & SegmentFlag.BAD)
            menu.addAction("Unmark bad" if bad else "Mark bad", lambda: self._edit(s.mark_segment_bad, name, index, not bad))
            menu.addAction("Re-derive progress", lambda: self._edit(s.derive_progress, name, index))
        elif s.kind == "gestures":
            starts = s.segments(name)["start"]
            after = starts[starts > frame]
            z = int(min(frame + int(self.model.fps), self.model.n_frames, *(after[:1].tolist())))
            menu.addAction(f"Add a {CLASSES[self.current_class]} segment here (up to 1 s)",
                           lambda: self._edit(s.add_segment, name, frame, z, self.current_class))
        menu.addSeparator()
        bad_stream = BAD in s.state(name).flags
        menu.addAction("Unmark stream bad" if bad_stream else "Mark stream bad",
                       lambda: self._edit(s.mark_stream_bad, name, not bad_stream))
        return menu

    def _segment_menu(self, index: int, frame: int, where: QtCore.QPoint) -> None:
        if self.session is not None and self.stream:
            self.segment_menu(index, frame).popup(where)

    def undo(self) -> None:
        if self.session is not None:
            e = self.session.undo()
            self.statusBar().showMessage(f"undone: {e.text}" if e else "nothing to undo", 3000)

    def redo(self) -> None:
        if self.session is not None:
            e = self.session.redo()
            self.statusBar().showMessage(f"redone: {e.text}" if e else "nothing to redo", 3000)

    def save(self) -> None:
        if self.session is None:
            return
        try:
            self.session.save()
        except ToucheError as e:
            self.statusBar().showMessage(f"not saved: {e}", 10000)
            return
        self.statusBar().showMessage(f"saved {self.session.path}", 4000)
        if self.stream in self.session.names():
            self.open_stream(self.stream)

    def split(self) -> None:
        i = self._selected()
        if i >= 0:
            self._edit(self.session.split, self.stream, i, self.model.playhead)

    def merge(self) -> None:
        i = self._selected()
        if i >= 0:
            self._edit(self.session.merge, self.stream, i)

    def delete(self) -> None:
        i = self._selected()
        if i >= 0:
            self._edit(self.session.delete, self.stream, i)
            self.model.select(-1, jump=False)

    def set_class(self, c: int) -> None:
        self.current_class = c
        if self.model is not None and self.model.selected >= 0:
            self._edit(self.session.set_class, self.stream, self.model.selected, c)
        self._show_frame()

    def toggle_segment_bad(self) -> None:
        i = self._selected()
        if i >= 0:
            bad = not (int(self.session.segments(self.stream)["flags"][i]) & SegmentFlag.BAD)
            self._edit(self.session.mark_segment_bad, self.stream, i, bad)

    def toggle_stream_bad(self) -> None:
        if self.session is not None and self.stream:
            bad = BAD not in self.session.state(self.stream).flags
            self._edit(self.session.mark_stream_bad, self.stream, bad)

    def derive_progress(self) -> None:
        i = self._selected()
        if i >= 0:
            self._edit(self.session.derive_progress, self.stream, i)

    def trim_to_view(self) -> None:
        if self.model is not None:
            a, z = self.model.view_frames()
            self._edit(self.session.trim, self.stream, a, min(z, self.model.n_frames))

    def toggle_play(self) -> None:
        if self.model is not None:
            self.model.set_playing(not self.model.playing)

    def _step(self, frames: int, seconds: float | None = None) -> None:
        if self.model is not None:
            self.model.step(int(round(seconds * self.model.fps)) * int(np.sign(frames)) if seconds else frames)

    def _speed_step(self, d: int) -> None:
        self.speed.setCurrentIndex(int(np.clip(self.speed.currentIndex() + d, 0, len(SPEEDS) - 1)))

    def jump_to(self, stream: str, start: int, stop: int) -> None:
        if self.session is None or stream not in self.session.names():
            return
        if stream != self.stream:
            self.open_stream(stream)
        m = self.model
        i = self.session.segment_at(stream, start)
        if i >= 0 and int(self.session.segments(stream)["start"][i]) == start:
            m.select(i)
        else:
            m.set_playhead(start)
        span = max((stop - start) / m.fps * 3, 2.0)
        mid = (start + stop) / 2 / m.fps
        m.set_view(mid - span / 2, mid + span / 2)

    def run_qa(self) -> None:
        if self.session is None:
            return
        try:
            report = run_qa_session(self.session)
        except ToucheError as e:
            self.statusBar().showMessage(str(e), 6000)
            return
        self.qa.set_report(report)
        self.statusBar().showMessage(f"QA: {report['summary']['suspicious']} suspicious"
                                     + (" (with unsaved edits)" if report.get("unsaved_edits") else ""), 5000)

    # --- screenshots and closing ---------------------------------------------------------
    def screenshot(self) -> QtGui.QImage:
        """The window as an image, with the 3D view rendered into it."""
        img = self.grab().toImage()
        if self.scene is not None and self.scene.isVisible():
            gl_img = self.scene.grab_image()
            pos = self.scene.mapTo(self, QtCore.QPoint(0, 0))
            p = QtGui.QPainter(img)
            p.drawImage(QtCore.QRect(pos, self.scene.size()), gl_img)
            p.end()
        return img

    def closeEvent(self, ev: QtGui.QCloseEvent) -> None:
        if self.session is not None and self.session.dirty and self.ask_on_close:
            answer = QtWidgets.QMessageBox.question(
                self, "Unsaved edits", "Save the edits before closing?",
                QtWidgets.QMessageBox.StandardButton.Save | QtWidgets.QMessageBox.StandardButton.Discard
                | QtWidgets.QMessageBox.StandardButton.Cancel)
            if answer == QtWidgets.QMessageBox.StandardButton.Cancel:
                ev.ignore()
                return
            if answer == QtWidgets.QMessageBox.StandardButton.Save:
                self.save()
        self.play_timer.stop()
        self.fill_timer.stop()
        self.video.set_video(None)
        if self.session is not None:
            self.session.close()
            self.session = None
        super().closeEvent(ev)
