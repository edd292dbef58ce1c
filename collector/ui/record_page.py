"""The Record page: a Qt view over :class:`collector.record_model.RecordModel`.

The form (:mod:`collector.ui.record_form`: device, subject, protocol, recogniser, reference
video), a large prompt with the strike direction, a live 3D view of head, hands and blade with
its legend, scrolling plots of the tracked signals (and of the recogniser), counters (takes
done / to do, fps, dropped frames), the list of takes with their flags by name and, with a
recogniser run chosen, whether and how early the model recognised each one, and a per-class
table. After a session: where it was saved, and Open in Label. Keys: Ctrl+Return start,
P pause/resume, R redo the last take, Esc stop (the form is disabled while a session runs, so
the keys never go into a field). The sampler runs in its own process; this page only reads its
shared rings on a 30 Hz timer.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PySide6 import QtCore, QtGui, QtWidgets

from collector.record_model import RecordModel
from collector.ui.record_form import RecordForm, default_out_path
from collector.ui.record_widgets import ModelFeedback, PromptWidget, class_text, take_text
from touche import ToucheError
from touche.geometry import blade_from_controller
from touche.ui.live_plots import LivePlots
from touche.ui.page import Page

STATE_TEXT = {
    "idle": "Choose a device and a subject, then Start (Ctrl+Return)",
    "starting": "Starting the sampler…",
    "ready": "Ready",
    "countdown": "Get ready…",
    "prompt": "Hold the button and strike",
    "take": "Recording the take…",
    "gap": "Good. Next:",
    "rest": "Rest break",
    "paused": "Paused (P resumes)",
    "lost": "Device lost: reconnect it; the take will be asked again",
    "done": "Session complete",
    "error": "Error",
}


def finished_text(done: int, total: int) -> str:
    if done < total:
        return f"Stopped early ({done}/{total} takes): saved"
    return f"Session complete ({done}/{total} takes): saved"


class RecordPage(Page):
    """The view: takes a :class:`RecordModel`, subscribes to it, writes user input back."""

    def __init__(self, model: RecordModel, parent: QtWidgets.QWidget | None = None, *, scene: bool = True,
                 poll_hz: float = 30.0) -> None:
        super().__init__(parent)
        self.model = model
        self.setObjectName("RecordPage")
        self.setFocusPolicy(QtCore.Qt.FocusPolicy.StrongFocus)  # the keys work with the form disabled
        root = QtWidgets.QHBoxLayout(self)
        left = QtWidgets.QVBoxLayout()
        self.form = RecordForm(model)
        self.out_path = self.form.out_path  # the file field, which the shell's tests fill in
        scroll = QtWidgets.QScrollArea()  # scrolls on a small or scaled screen instead of being cut off
        scroll.setWidget(self.form)
        scroll.setWidgetResizable(True)
        scroll.setFrameShape(QtWidgets.QFrame.Shape.NoFrame)
        scroll.setHorizontalScrollBarPolicy(QtCore.Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        scroll.setMinimumWidth(self.form.minimumSizeHint().width() + 16)
        left.addWidget(scroll, 1)
        left.addLayout(self._build_buttons())
        root.addLayout(left, 0)
        root.addLayout(self._build_centre(), 2)
        root.addLayout(self._build_right(scene), 3)
        self._shortcuts()
        self.timer = QtCore.QTimer(self)
        self.timer.setInterval(int(1000 / poll_hz))
        self.timer.timeout.connect(self.model.poll)
        model.subscribe(self._on_model)
        self._show_status()

    # --- building ----------------------------------------------------------------------------------
    def _build_buttons(self) -> QtWidgets.QGridLayout:
        buttons = QtWidgets.QGridLayout()
        self.start_button = QtWidgets.QPushButton("Start (Ctrl+Return)")
        self.start_button.setToolTip("start the session: the sampler and the file writer start in their own processes")
        self.pause_button = QtWidgets.QPushButton("Pause (P)")
        self.pause_button.setCheckable(True)
        self.pause_button.setToolTip("pause the prompts (a take being held is kept, flagged incomplete); P again resumes")
        self.redo_button = QtWidgets.QPushButton("Redo last (R)")
        self.redo_button.setToolTip("flag the last good take 'redo' and ask for its class again, next")
        self.stop_button = QtWidgets.QPushButton("Stop (Esc)")
        self.stop_button.setToolTip("end the session now; the file is complete and everything recorded is kept")
        self.start_button.clicked.connect(self.start)
        self.pause_button.clicked.connect(self.toggle_pause)
        self.redo_button.clicked.connect(self.model.redo)
        self.stop_button.clicked.connect(self.stop)
        buttons.addWidget(self.start_button, 0, 0, 1, 2)
        buttons.addWidget(self.pause_button, 1, 0)
        buttons.addWidget(self.redo_button, 1, 1)
        buttons.addWidget(self.stop_button, 2, 0, 1, 2)
        self.error = QtWidgets.QLabel()
        self.error.setWordWrap(True)
        self.error.setStyleSheet("color: #ff7060;")
        buttons.addWidget(self.error, 3, 0, 1, 2)
        return buttons

    def _build_centre(self) -> QtWidgets.QVBoxLayout:
        centre = QtWidgets.QVBoxLayout()
        self.prompt = PromptWidget()
        self.state_label = QtWidgets.QLabel()
        self.state_label.setAlignment(QtCore.Qt.AlignmentFlag.AlignCenter)
        self.state_label.setStyleSheet("font-size: 15pt;")
        self.state_label.setWordWrap(True)  # the page fits a 1000-pixel-wide screen
        self.counters = QtWidgets.QLabel()
        self.counters.setWordWrap(True)
        self.counters.setAlignment(QtCore.Qt.AlignmentFlag.AlignCenter)
        self.counters.setStyleSheet("font-size: 11pt; font-family: monospace;")
        self.counters.setToolTip("good takes done / asked, flagged takes, the sampler's rate, and frames it "
                                 "dropped (no sample for the tick), took late, or lost (device disconnected)")
        self.saved = QtWidgets.QLabel()
        self.saved.setTextInteractionFlags(QtCore.Qt.TextInteractionFlag.TextSelectableByMouse)
        self.saved.setWordWrap(True)
        self.open_label = QtWidgets.QPushButton("Open in Label")
        self.open_label.setToolTip("open the recorded file on the Label page")
        self.open_label.clicked.connect(self.open_in_label)
        saved_row = QtWidgets.QHBoxLayout()
        saved_row.addWidget(self.saved, 1)
        saved_row.addWidget(self.open_label)
        self.takes_list = QtWidgets.QListWidget()
        self.takes_list.setWordWrap(True)  # a long line (flags, the model's judgement) wraps, never scrolls
        self.takes_list.setToolTip("the takes, newest first: class, duration, flags and the model's judgement")
        self.feedback = ModelFeedback()
        lists = QtWidgets.QHBoxLayout()
        lists.addWidget(self.takes_list, 3)
        lists.addWidget(self.feedback, 2)
        centre.addWidget(self.prompt, 2)
        centre.addWidget(self.state_label)
        centre.addWidget(self.counters)
        centre.addLayout(saved_row)
        centre.addLayout(lists, 3)
        self._show_saved(None)
        return centre

    def _build_right(self, scene: bool) -> QtWidgets.QVBoxLayout:
        right = QtWidgets.QVBoxLayout()
        self.scene = None
        if scene:
            from touche.ui.scene import PLAYER_LEGEND, SceneView

            self.scene = SceneView()
            self.scene.setMinimumSize(220, 180)
            self.scene.set_camera(distance=3.6, elevation=15.0, azimuth=-60.0, center=(0.0, 1.3, -0.4))
            self.scene.set_legend(PLAYER_LEGEND)
            right.addWidget(self.scene, 3)
        self.plots = LivePlots([("upper hand (m)", ["x", "y", "z"]), ("head (m)", ["x", "y", "z"]),
                                ("button / label", ["button", "label / 8"]),
                                ("model", ["progress", "class / 8"])], window_s=8.0)
        self.plots.setMinimumSize(220, 240)
        self.plots.setToolTip("the last 8 s: the upper hand and the head, the button and the prompted label, "
                              "and the recogniser's class and progress")
        right.addWidget(self.plots, 3)
        return right

    def _shortcuts(self) -> None:
        for keys, slot in (("Ctrl+Return", self.start), ("Ctrl+Enter", self.start), ("P", self.toggle_pause),
                           ("R", self.model.redo), ("Esc", self.stop)):
            sc = QtGui.QShortcut(QtGui.QKeySequence(keys), self)
            sc.setContext(QtCore.Qt.ShortcutContext.WidgetWithChildrenShortcut)
            sc.activated.connect(slot)

    def _refresh_form_from_model(self) -> None:
        self.form.refresh()

    # --- actions -----------------------------------------------------------------------------------
    def start(self) -> None:
        if self.model.running:
            return
        try:
            self.form.apply()
            self.model.start()
        except ToucheError as e:
            self.error.setText(str(e))
            return
        self.error.setText("")
        self.takes_list.clear()
        self.plots.clear()
        self._show_saved(None)
        self.feedback.set_enabled_run(self.model.recognizer)
        self.feedback.set_scores(self.model.class_scores())
        self.form.set_running(True)
        self.setFocus()  # the field that had the focus is disabled now
        self.timer.start()

    def toggle_pause(self) -> None:
        if not self.model.running:
            self.pause_button.setChecked(False)
            return
        if self.model.status.state == "paused":
            self.model.resume()
        else:
            self.model.pause()

    def stop(self) -> None:
        self.model.stop()
        self.timer.stop()
        self.model.poll()

    def open_in_label(self) -> None:
        if self.model.status.path:
            self.openRequested.emit("Label", self.model.status.path)

    # --- what the shell asks ----------------------------------------------------------------------
    def busy_reason(self) -> str:
        if not self.model.running:
            return ""
        st = self.model.status
        return f"A recording is running ({st.takes_done}/{st.takes_total} takes, into {self.model.out_path})"

    def stop_work(self) -> None:
        self.stop()

    def shutdown(self) -> None:
        self.timer.stop()
        self.model.close()

    # --- model -> view -----------------------------------------------------------------------------
    def _on_model(self, model: RecordModel, changed: set[str]) -> None:
        if changed & {"status", "state", "prompt"}:
            self._show_status()
        if "take" in changed:
            self._show_takes()
        if "recognition" in changed:
            self.feedback.set_scores(model.class_scores())
        if "frames" in changed:
            self._show_frames()
        if model.status.state in ("finished", "error") and self.timer.isActive() and not model.running:
            self.timer.stop()  # polled until the sampler process has gone, so Start is enabled again
            self.form.set_running(False)
            self._show_status()
            if model.status.state == "finished":
                self._show_saved(model.status.path)
                if Path(self.form.out_path.text().strip()) == model.out_path:
                    self.form.out_path.setText(default_out_path(model.subject.name))  # ready for the next session

    def _show_saved(self, path: str | None) -> None:
        self.saved.setText(f"Saved to {path}" if path else "")
        self.saved.setVisible(bool(path))
        self.open_label.setVisible(bool(path))

    def _show_status(self) -> None:
        st = self.model.status
        label = st.prompted or (st.next if st.state in ("gap", "countdown", "rest") else 0)
        self.prompt.set_prompt(label, class_text(label) if label else "", active=st.state in ("prompt", "take"))
        if st.state == "finished":
            text = finished_text(st.takes_done, st.takes_total)
        else:
            text = STATE_TEXT.get(st.state, st.state)
        if st.state in ("countdown", "rest") and st.seconds_left > 0:
            text += f"  {st.seconds_left:.0f} s"
        self.state_label.setText(text)
        if st.state == "error":
            self.error.setText(st.error)
        self.counters.setText(
            f"takes {st.takes_done}/{st.takes_total}  flagged {st.flagged}   {st.fps:5.1f} fps   "
            f"dropped {st.dropped}  late {st.late}  lost {st.lost}"
        )
        running = self.model.running
        self.start_button.setEnabled(not running)
        for w in (self.pause_button, self.redo_button, self.stop_button):
            w.setEnabled(running)
        paused = running and st.state == "paused"
        self.pause_button.setChecked(paused)
        self.pause_button.setText("Resume (P)" if paused else "Pause (P)")
        if self.model.recognizer and running:
            self.feedback.show_now(st)

    def _show_takes(self) -> None:
        self.takes_list.clear()
        fps = self.model.config.fps
        for k in self.model.takes[-50:][::-1]:
            self.takes_list.addItem(take_text(k, fps))

    def _show_frames(self) -> None:
        m = self.model
        data = m.latest(int(self.plots.window_s * m.config.fps) + 2)
        if data is None or len(data["t"]) == 0:
            return
        upper_key = "right" if m.subject.handedness == "right" else "left"
        if self.scene is not None:
            head, left, right = data["head"][-1], data["left"][-1], data["right"][-1]
            blade = blade_from_controller(data[upper_key][-1], m.config.blade_m)
            tracked = tuple(bool(x) for x in data["tracked"][-1] > 0.5)
            self.scene.show_devices(head, left, right, blade=blade, tracked=tracked)
        values = {
            "upper hand (m)": data[upper_key][:, :3],
            "head (m)": data["head"][:, :3],
            "button / label": np.column_stack([data["button"], data["label"] / 8.0]),
        }
        rec = m.latest_recognition(len(data["t"]))
        if rec is not None and len(rec["t"]):
            values["model"] = (rec["t"], np.column_stack([rec["progress"], rec["label"] / 8.0]))
        self.plots.set_data(data["t"], values)
