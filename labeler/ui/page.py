"""``LabelPage``: browse, play, edit and quality-check a gestures or mocap file.

A view over Qt-free models: the :class:`~labeler.document.LabelDocument` the shell passes in
(which file is open, its ``EditSession``: edits, undo, save), and per file a ``BrowserModel``
(the list and its filters) and a ``TimelineModel`` (view, playhead, playback). The 3D view is
the shared ``touche.ui.scene.SceneView``; the timeline rows are ``touche.ui.timeline`` widgets.
The shell owns File (open, save), Edit > Undo/Redo and the window; this page adds its Label
and Playback menus. Playback follows the wall clock (the model keeps the fraction of a frame),
so every speed plays at its rate on any frame rate; it stops at the end of the selected
segment with a hint, or loops. The edits of segments are :class:`SegmentCommands`' (on the
selection: Ctrl+click and Shift+click select several).
"""

from __future__ import annotations

import os
import time

import numpy as np
from PySide6 import QtCore, QtGui, QtWidgets

from labeler.browser import BrowserModel
from labeler.document import LabelDocument
from labeler.qa import run_qa_session
from labeler.timeline import TimelineModel
from labeler.ui.panels import BrowserView, HelpOverlay, QAPanel
from labeler.ui.segment_commands import SegmentCommands
from labeler.ui.transport import SPEEDS, Transport
from labeler.ui.video import VideoPane
from labeler.video import video_index
from touche import ToucheError
from touche.data import CLASSES
from touche.geometry import blade_from_controller
from touche.ui.forms import bare_column
from touche.ui.page import Page
from touche.ui.timeline import TimelineView

NO_FILE = ("<h3>No file open</h3><p>Open a gestures recording or a mocap file: File &gt; Open (Ctrl+O), "
           "a recent file, or the button below. The Record page's Open in Label brings a new recording "
           "here.</p><p>F1 lists the keys.</p>")
ENDED = {"segment": "stopped at the end of the selected segment: L loops it, Esc clears the selection",
         "stream": "end of the stream"}


class LabelPage(SegmentCommands, Page):
    def __init__(self, document: LabelDocument, parent: QtWidgets.QWidget | None = None, *,
                 with_3d: bool = True) -> None:
        super().__init__(parent)
        self.document_model = document
        self.browser: BrowserModel | None = None
        self.browser_view: BrowserView | None = None
        self.model: TimelineModel | None = None
        self.timeline: TimelineView | None = None
        self.stream: str | None = None
        self.current_class = 1
        self._last_tick = time.monotonic()

        # browser | centre (3D + video on top, the timeline below, the transport) | QA
        root = QtWidgets.QHBoxLayout(self)
        root.setContentsMargins(2, 2, 2, 2)
        self.sides = QtWidgets.QSplitter(QtCore.Qt.Orientation.Horizontal)
        root.addWidget(self.sides)
        self.sides.addWidget(self._build_browser_holder())
        self.sides.addWidget(self._build_centre(with_3d))
        self.qa = QAPanel()
        self.qa.jump.connect(self.jump_to)
        self.qa.runRequested.connect(self.run_qa)
        self.sides.addWidget(self.qa)
        self.sides.setStretchFactor(1, 1)
        self.sides.setSizes([300, 900, 260])
        self.help = HelpOverlay(self)
        self._build_actions()
        self._build_timers()
        document.subscribe(self._on_document)
        if document.session is not None:
            self._show_file()

    @property
    def session(self):
        return self.document_model.session

    # --- building ------------------------------------------------------------------------
    def _build_browser_holder(self) -> QtWidgets.QWidget:
        """Where each file's ``BrowserView`` goes; a "no file open" label until then."""
        self.browser_holder, _ = bare_column()
        self.no_streams = QtWidgets.QLabel("no file open")
        self.no_streams.setAlignment(QtCore.Qt.AlignmentFlag.AlignTop | QtCore.Qt.AlignmentFlag.AlignHCenter)
        self.browser_holder.layout().addWidget(self.no_streams)
        return self.browser_holder

    def _build_centre(self, with_3d: bool) -> QtWidgets.QWidget:
        """The 3D view and the video side by side, the timeline below them, the transport last."""
        central = QtWidgets.QWidget()
        self._central_layout = QtWidgets.QVBoxLayout(central)
        self._central_layout.setContentsMargins(2, 2, 2, 2)
        self.splitter = QtWidgets.QSplitter(QtCore.Qt.Orientation.Vertical)
        self._central_layout.addWidget(self.splitter)
        self.splitter.addWidget(self._build_views(with_3d))
        self._timeline_holder, _ = bare_column()
        self.empty_hint = self._build_empty_hint()
        self._timeline_holder.layout().addWidget(self.empty_hint)
        self.splitter.addWidget(self._timeline_holder)
        self.splitter.setSizes([380, 520])
        self.transport = Transport()
        self._central_layout.addWidget(self.transport)
        self._connect_transport()
        return central

    def _build_views(self, with_3d: bool) -> QtWidgets.QSplitter:
        top = QtWidgets.QSplitter(QtCore.Qt.Orientation.Horizontal)
        if with_3d:
            from touche.ui.scene import SceneView

            self.scene = SceneView()
        else:
            self.scene = None
        self.scene_widget = self.scene or QtWidgets.QLabel("3D view off")
        self.scene_widget.setMinimumSize(240, 180)
        top.addWidget(self.scene_widget)
        self.video = VideoPane()
        top.addWidget(self.video)
        top.setSizes([700, 300])
        return top

    def _build_timers(self) -> None:
        """Playback ticks every 15 ms; ``fill_timer`` summarises the timeline's overview when idle."""
        self.play_timer = QtCore.QTimer(self)
        self.play_timer.setInterval(15)
        self.play_timer.timeout.connect(self._tick)
        self.fill_timer = QtCore.QTimer(self)
        self.fill_timer.setInterval(0)
        self.fill_timer.timeout.connect(self._fill)

    def _build_empty_hint(self) -> QtWidgets.QWidget:
        box = QtWidgets.QWidget()
        v = QtWidgets.QVBoxLayout(box)
        v.addStretch(1)
        text = QtWidgets.QLabel(NO_FILE)
        text.setWordWrap(True)
        text.setAlignment(QtCore.Qt.AlignmentFlag.AlignCenter)
        v.addWidget(text)
        self.open_button = QtWidgets.QPushButton("Open a file…")
        self.open_button.setToolTip("choose a gestures or mocap file to open here")
        self.open_button.clicked.connect(self.ask_open)
        v.addWidget(self.open_button, 0, QtCore.Qt.AlignmentFlag.AlignHCenter)
        v.addStretch(2)
        return box

    def ask_open(self) -> None:
        """Choose a file and ask the shell to open it here (it asks about unsaved edits first)."""
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, "Open", "", "Touché datasets (*.h5);;All files (*)")
        if path:
            self.openRequested.emit("Label", path)

    def _connect_transport(self) -> None:
        t = self.transport
        self.play_button, self.speed, self.loop = t.play_button, t.speed, t.loop
        self.position, self.class_label = t.position, t.class_label
        t.play_button.clicked.connect(self.toggle_play)
        t.back.clicked.connect(lambda: self._step(-1))
        t.forward.clicked.connect(lambda: self._step(1))
        t.speed.currentIndexChanged.connect(lambda i: self.model and self.model.set_speed(SPEEDS[i]))
        t.loop.toggled.connect(lambda on: self.model and self.model.set_loop(on))

    def _build_actions(self) -> None:
        act = self.add_action
        e = self.label_menu = QtWidgets.QMenu("&Label", self)
        act(e, "Select segments in view", "Ctrl+A", lambda: self.model and self.model.select_in_view())
        act(e, "Clear the selection", "Esc", lambda: self.model and self.model.select(-1, jump=False))
        e.addSeparator()
        act(e, "Split at playhead", "S", self.split)
        act(e, "Merge with next", "M", self.merge)
        act(e, "Delete segments", ["Delete", "Backspace"], self.delete)
        act(e, "Mark segments bad", "B", self.toggle_segment_bad)
        act(e, "Mark stream bad", "Shift+B", self.toggle_stream_bad)
        act(e, "Re-derive progress", "R", self.derive_progress)
        act(e, "Trim to visible range", "T", self.trim_to_view)
        e.addSeparator()
        for c in range(1, len(CLASSES)):
            act(e, f"Class {CLASSES[c]}", str(c), lambda _=False, c=c: self.set_class(c))
        prompted = e.addMenu("Prompted class")
        for c in range(len(CLASSES)):
            act(prompted, CLASSES[c], None, lambda _=False, c=c: self.set_prompted(c))
        e.addSeparator()
        act(e, "Run quality checks", None, self.run_qa)
        act(e, "Next QA finding", "Q", lambda: self.qa.step(1))
        act(e, "Previous QA finding", "Shift+Q", lambda: self.qa.step(-1))
        v = self.playback_menu = QtWidgets.QMenu("&Playback", self)
        m = lambda: self.model  # noqa: E731 (the model changes with the stream)
        act(v, "Play / pause", "Space", self.toggle_play)
        act(v, "Previous frame", "Left", lambda: self._step(-1))
        act(v, "Next frame", "Right", lambda: self._step(1))
        act(v, "Back one second", "Shift+Left", lambda: self._step(-90, seconds=1.0))
        act(v, "Forward one second", "Shift+Right", lambda: self._step(90, seconds=1.0))
        act(v, "Start", "Home", lambda: m() and m().set_playhead(0))
        act(v, "End", "End", lambda: m() and m().set_playhead(m().n_frames - 1))
        act(v, "Previous segment", ["Alt+Left", "Shift+Tab"], lambda: m() and m().select_next(-1))
        act(v, "Next segment", ["Alt+Right", "Tab"], lambda: m() and m().select_next(1))
        act(v, "Slower", "[", lambda: self._speed_step(-1))
        act(v, "Faster", "]", lambda: self._speed_step(1))
        act(v, "Loop", "L", self.transport.loop.toggle)
        act(v, "Zoom in", ["+", "="], lambda: m() and m().zoom(1.5, m().playhead / m().fps))
        act(v, "Zoom out", "-", lambda: m() and m().zoom(1 / 1.5, m().playhead / m().fps))
        act(v, "Show all", "0", lambda: m() and m().show_all())
        act(v, "Scroll back", "PgUp", lambda: m() and m().scroll(-0.5))
        act(v, "Scroll forward", "PgDown", lambda: m() and m().scroll(0.5))
        v.addSeparator()
        act(v, "Keyboard shortcuts", ["F1", "?", "Shift+?"], self.help.toggle)

    def page_menus(self) -> list[QtWidgets.QMenu]:
        return [self.label_menu, self.playback_menu]

    # --- files and streams ---------------------------------------------------------------
    # --- the document (the shell's File menu calls these) -----------------------------------
    def document(self) -> str | None:
        return None if self.document_model.path is None else str(self.document_model.path)

    def is_modified(self) -> bool:
        return self.document_model.dirty

    def open_file(self, path: str | os.PathLike) -> None:
        """Open ``path`` (one-line ``DatasetError`` on a bad file; the shell asked about unsaved edits)."""
        self.document_model.open(path)

    def save(self) -> bool:
        return self._saving(self.document_model.save)

    def save_as(self, path: str | os.PathLike) -> bool:
        return self._saving(lambda: self.document_model.save_as(path))

    def save_as_filter(self) -> str:
        return "Touché datasets (*.h5)" if self.session is not None else ""

    def _saving(self, fn) -> bool:
        """Save with ``fn``; the curator keeps the stream, the view, the playhead and the selection."""
        if self.session is None:
            return True
        stream, m = self.stream, self.model
        kept = (m.x0, m.x1, m.playhead, m.selected_indices(), m.selected) if m is not None else None
        try:
            fn()
        except ToucheError as e:
            self.errorRaised.emit(f"not saved: {e}")
            return False
        self.statusMessage.emit(f"saved {self.session.path}", 4000)
        if stream in self.session.names() and kept is not None:
            if stream != self.stream or self.model is None:  # Save As opened the file afresh
                self.open_stream(stream)
            x0, x1, playhead, selection, selected = kept
            m = self.model
            m.set_view(x0, x1)
            m.set_playhead(min(playhead, m.n_frames - 1), follow=False)
            n = len(self.session.segments(stream)) if self.session.kind == "gestures" else 0
            m.selection = {i for i in selection if i < n}
            m.selected = selected if selected < n else -1
            m._emit("selection")
            self.video.set_video(video_index(self.session, stream))  # a saved trim moved the frame times
            self._show_frame()
        return True

    def can_undo(self) -> bool:
        return bool(self.session and self.session.can_undo)

    def can_redo(self) -> bool:
        return bool(self.session and self.session.can_redo)

    def _on_document(self, what: str, stream: str | None) -> None:
        if what == "opened":
            self._show_file()
        elif what == "closed":
            self._show_no_file()
        elif what == "saved" and self.stream and self.session and self.stream not in self.session.names():
            self.stream = None
        if what in ("opened", "closed", "history", "saved"):
            self.stateChanged.emit()

    def _show_file(self) -> None:
        session = self.session
        self.play_timer.stop()
        self.browser = BrowserModel(session)
        view = BrowserView(self.browser)
        view.streamActivated.connect(self.open_stream)
        self._set_browser(view)
        self.qa.set_report(None)
        if self.scene is not None:
            self.scene.clear()
        self.stream = None
        names = session.names()
        if names:
            self.open_stream(names[0])

    def _show_no_file(self) -> None:
        self.play_timer.stop()
        self.fill_timer.stop()
        if self.model is not None:
            self.model.close()
            self.model = None
        self._drop_timeline()
        self.stream = None
        self.browser = None
        self._set_browser(self.no_streams)
        self.qa.set_report(None)
        self.video.set_video(None)
        if self.scene is not None:
            self.scene.clear()
        self.position.set_text("")
        self.transport.hint.set_text("")
        self.empty_hint.show()

    def _drop_timeline(self) -> None:
        """The old timeline goes now, not at the next deferred delete: its file may be closed."""
        if self.timeline is not None:
            self._timeline_holder.layout().removeWidget(self.timeline)
            self.timeline.hide()
            self.timeline.setParent(None)
            self.timeline.deleteLater()
            self.timeline = None

    def _set_browser(self, widget: QtWidgets.QWidget) -> None:
        layout = self.browser_holder.layout()
        while layout.count():
            old = layout.takeAt(0).widget()
            if old is not None and old is not widget:
                old.setParent(None) if old is self.no_streams else old.deleteLater()
        layout.addWidget(widget)
        widget.show()
        self.browser_view = widget if isinstance(widget, BrowserView) else None

    def open_stream(self, name: str) -> None:
        assert self.session is not None
        self.stream = name
        self.play_timer.stop()
        if self.model is not None:
            self.model.close()
        self.model = TimelineModel(self.session, name)
        self.model.set_speed(self.transport.speed_value)
        self.model.set_loop(self.loop.isChecked())
        self.empty_hint.hide()
        self.transport.hint.set_text("")
        if self.browser_view is not None:
            self.browser_view.set_current(name)
        self.model.subscribe(self._on_model)
        self._drop_timeline()
        layout = self._timeline_holder.layout()
        classes = CLASSES if self.session.kind == "gestures" else ("clip",)
        if self.scene is not None:
            from touche.ui.scene import PLAYER_LEGEND

            self.scene.set_legend(PLAYER_LEGEND if self.session.kind == "gestures" else None)
        self.timeline = TimelineView(self.model, classes, show_progress=self.session.kind == "gestures")
        layout.addWidget(self.timeline)
        lt = self.timeline.labels
        lt.boundaryMoved.connect(lambda i, side, f: self._edit(self.session.move_boundary, name, i, side,
                                                               self.clamp_boundary(i, side, f)))
        lt.segmentDrawn.connect(lambda a, z: self._edit(self.session.add_segment, name, a, z, self.current_class))
        lt.segmentClicked.connect(lambda i, mode: self.model.select(i, jump=False, mode=mode))
        lt.playheadMoved.connect(lambda f: self.model.set_playhead(f, follow=False))
        lt.menuRequested.connect(self._segment_menu)
        if self.timeline.progress is not None:
            self.timeline.progress.progressDragged.connect(lambda f, v: self._edit(self.session.edit_progress, name, f, v))
        self.video.set_video(video_index(self.session, name))
        self.timeline.redraw()
        self._show_frame()
        self.fill_timer.start()

    # --- model events --------------------------------------------------------------------
    def _on_model(self, what: str) -> None:
        if what in ("playhead", "data", "selection"):
            self._show_frame()
        elif what == "playback" and self.model is not None:
            m = self.model
            self.transport.set_playing(m.playing)
            if m.playing and not self.play_timer.isActive():
                self._last_tick = time.monotonic()
                self.transport.hint.set_text("")
                self.play_timer.start()
            elif not m.playing:
                self.play_timer.stop()
                if m.ended:
                    self.transport.hint.set_text(ENDED[m.ended])
                    self.statusMessage.emit(ENDED[m.ended], 5000)
        elif what == "view":
            self.fill_timer.start()

    def _show_frame(self) -> None:
        m, s = self.model, self.session
        if m is None or s is None or m.n_frames == 0:
            return
        f = m.playhead
        t = float(s.read(self.stream, "t", f, f + 1)[0])
        chosen = m.selected_indices()
        cls = ""
        if s.kind == "gestures":
            i = s.segment_at(self.stream, f)
            cls = CLASSES[int(s.segments(self.stream)["label"][i])] if i >= 0 else "none"
            _, prog = s.labels(self.stream, f, f + 1)
            cls = f"{cls} {prog[0]:.2f}"
        picked = "" if not chosen else (f"segment {chosen[0]}" if len(chosen) == 1 else f"{len(chosen)} segments")
        self.position.set_text(f"frame {f} / {m.n_frames}  t {t:8.3f} s  {cls}  {picked}")
        self.class_label.set_text(f"new segments: {CLASSES[self.current_class]}")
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
            self.statusMessage.emit(str(e), 6000)
            return
        self.statusMessage.emit(f"{edit.text}", 3000)

    def _segment_menu(self, index: int, frame: int, where: QtCore.QPoint) -> None:
        if self.session is not None and self.stream:
            self.segment_menu(index, frame).popup(where)

    def undo(self) -> None:
        if self.session is not None:
            e = self.session.undo()
            self.statusMessage.emit(f"undone: {e.text}" if e else "nothing to undo", 3000)

    def redo(self) -> None:
        if self.session is not None:
            e = self.session.redo()
            self.statusMessage.emit(f"redone: {e.text}" if e else "nothing to redo", 3000)

    def toggle_play(self) -> None:
        if self.model is not None:
            if self.model.playing:
                self._tick()  # pausing shows the frame of this moment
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
            self.statusMessage.emit(str(e), 6000)
            return
        self.qa.set_report(report)
        self.statusMessage.emit(f"QA: {report['summary']['suspicious']} suspicious"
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

    def shutdown(self) -> None:
        self.play_timer.stop()
        self.fill_timer.stop()
        self.video.set_video(None)
        self.document_model.close()
