"""The Record page: a Qt view over :class:`collector.record_model.RecordModel`.

Device picker (with the reason a backend is unavailable, and the VR hardware seen on USB),
subject form, protocol, a large prompt with the strike direction, a live 3D view of head,
hands and blade, scrolling plots of the tracked signals, counters (takes done / to do, fps,
dropped frames) and keyboard shortcuts (Ctrl+Return start, P pause/resume, R redo the last
take, Esc stop). The sampler runs in its own process; this page only reads its shared ring on
a 30 Hz timer.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
from PySide6 import QtCore, QtGui, QtWidgets

from collector.record_model import RecordModel
from collector.session import SessionConfig, SessionError, Subject
from touche import ToucheError
from touche.data.schema import CLASS_DIRECTIONS, CLASSES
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
    "finished": "Session complete: saved",
    "error": "Error",
}


def default_out_path(subject: str) -> str:
    """A fresh file name to suggest: ``~/touche-recordings/SUBJECT_YYYYmmdd_HHMMSS.h5``."""
    return str(Path.home() / "touche-recordings" / f"{subject}_{time.strftime('%Y%m%d_%H%M%S')}.h5")


class PromptWidget(QtWidgets.QWidget):
    """A large arrow in the strike's direction (as the player sees it) and the class name."""

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.label = 0
        self.active = False
        self.caption = ""
        self.setMinimumSize(260, 220)

    def set_prompt(self, label: int, caption: str = "", active: bool = True) -> None:
        if (label, caption, active) != (self.label, self.caption, self.active):
            self.label, self.caption, self.active = int(label), caption, bool(active)
            self.update()

    def paintEvent(self, event) -> None:
        p = QtGui.QPainter(self)
        p.setRenderHint(QtGui.QPainter.RenderHint.Antialiasing)
        r = self.rect()
        p.fillRect(r, QtGui.QColor(30, 33, 40) if not self.active else QtGui.QColor(38, 48, 40))
        text_h = max(28, r.height() // 6)
        arrow_rect = r.adjusted(10, 10, -10, -text_h - 10)
        cx, cy = arrow_rect.center().x(), arrow_rect.center().y()
        radius = 0.42 * min(arrow_rect.width(), arrow_rect.height())
        if self.label in CLASS_DIRECTIONS:
            dx, dy = CLASS_DIRECTIONS[self.label]
            color = QtGui.QColor(120, 230, 140) if self.active else QtGui.QColor(150, 150, 160)
            pen = QtGui.QPen(color, max(6.0, radius / 7), QtCore.Qt.PenStyle.SolidLine, QtCore.Qt.PenCapStyle.RoundCap)
            p.setPen(pen)
            x0, y0 = cx - dx * radius, cy + dy * radius  # screen y grows downwards
            x1, y1 = cx + dx * radius * 0.75, cy - dy * radius * 0.75
            p.drawLine(QtCore.QPointF(x0, y0), QtCore.QPointF(x1, y1))
            ang = math.atan2(-dy, dx)
            head = [QtCore.QPointF(cx + dx * radius, cy - dy * radius)]
            for side in (-1, 1):
                a = ang + math.pi - side * 0.45
                head.append(QtCore.QPointF(cx + dx * radius + math.cos(a) * radius * 0.45,
                                           cy - dy * radius + math.sin(a) * radius * 0.45))
            p.setBrush(color)
            p.setPen(QtCore.Qt.PenStyle.NoPen)
            p.drawPolygon(QtGui.QPolygonF(head))
        font = p.font()
        font.setPointSizeF(max(12.0, text_h * 0.55))
        font.setBold(True)
        p.setFont(font)
        p.setPen(QtGui.QColor(235, 235, 240))
        p.drawText(QtCore.QRect(r.left(), r.bottom() - text_h - 6, r.width(), text_h),
                   QtCore.Qt.AlignmentFlag.AlignCenter, self.caption)
        p.end()


class RecordPage(Page):
    """The view: takes a :class:`RecordModel`, subscribes to it, writes user input back."""

    def __init__(self, model: RecordModel, parent: QtWidgets.QWidget | None = None, *, scene: bool = True,
                 poll_hz: float = 30.0) -> None:
        super().__init__(parent)
        self.model = model
        self.setObjectName("RecordPage")
        root = QtWidgets.QHBoxLayout(self)
        form = QtWidgets.QScrollArea()  # scrolls on a small or scaled screen instead of being cut off
        form.setWidget(self._build_form())
        form.setWidgetResizable(True)
        form.setFrameShape(QtWidgets.QFrame.Shape.NoFrame)
        form.setHorizontalScrollBarPolicy(QtCore.Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        form.setMaximumWidth(350)
        form.setMinimumWidth(300)
        root.addWidget(form, 0)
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
        self.takes_list = QtWidgets.QListWidget()
        self.takes_list.setMaximumHeight(150)
        centre.addWidget(self.prompt, 3)
        centre.addWidget(self.state_label)
        centre.addWidget(self.counters)
        centre.addWidget(self.takes_list, 1)
        root.addLayout(centre, 2)
        right = QtWidgets.QVBoxLayout()
        self.scene = None
        if scene:
            from touche.ui.scene import SceneView

            self.scene = SceneView()
            self.scene.setMinimumSize(220, 180)
            self.scene.set_camera(distance=3.6, elevation=15.0, azimuth=-60.0, center=(0.0, 1.3, -0.4))
            right.addWidget(self.scene, 3)
        self.plots = LivePlots([("upper hand (m)", ["x", "y", "z"]), ("head (m)", ["x", "y", "z"]),
                                ("button / label", ["button", "label / 8"])], window_s=8.0)
        self.plots.setMinimumSize(220, 240)
        right.addWidget(self.plots, 3)
        root.addLayout(right, 3)
        self._shortcuts()
        self.timer = QtCore.QTimer(self)
        self.timer.setInterval(int(1000 / poll_hz))
        self.timer.timeout.connect(self.model.poll)
        model.subscribe(self._on_model)
        self._refresh_form_from_model()
        self._show_status()

    # --- the form ----------------------------------------------------------------------------------
    def _build_form(self) -> QtWidgets.QWidget:
        box = QtWidgets.QWidget()
        box.setMaximumWidth(330)
        v = QtWidgets.QVBoxLayout(box)
        dev = QtWidgets.QGroupBox("Device")
        f = QtWidgets.QFormLayout(dev)
        self.source = QtWidgets.QComboBox()
        self.source_reason = QtWidgets.QLabel()
        self.source_reason.setWordWrap(True)
        self.source_reason.setStyleSheet("color: #d08070;")
        for info in self.model.backends():
            self.source.addItem(info.name if info.available else f"{info.name} (unavailable)", info.name)
            i = self.source.count() - 1
            item = self.source.model().item(i)
            item.setToolTip(info.reason or info.description)
            if not info.available:
                item.setEnabled(False)
            item.setData(info.reason, QtCore.Qt.ItemDataRole.UserRole + 1)
        self.source.currentIndexChanged.connect(self._source_changed)
        self.source_option = QtWidgets.QLineEdit()
        self.source_option.setPlaceholderText("replay: file.h5 · udp: port")
        self.hid_button = QtWidgets.QLineEdit()
        self.hid_button.setPlaceholderText("VID:PID[:BYTE.BIT] (optional)")
        f.addRow("source", self.source)
        f.addRow("", self.source_reason)
        f.addRow("option", self.source_option)
        f.addRow("HID button", self.hid_button)
        self.usb = QtWidgets.QLabel()
        self.usb.setWordWrap(True)
        self.usb.setStyleSheet("color: #a0a8b8; font-size: 8pt;")
        refresh = QtWidgets.QPushButton("Scan USB")
        refresh.clicked.connect(self.refresh_usb)
        f.addRow(refresh, self.usb)
        v.addWidget(dev)
        subj = QtWidgets.QGroupBox("Subject")
        f = QtWidgets.QFormLayout(subj)
        self.subject_name = QtWidgets.QLineEdit()
        self.height = QtWidgets.QDoubleSpinBox()
        self.height.setRange(1.0, 2.4)
        self.height.setSingleStep(0.01)
        self.height.setSuffix(" m")
        self.handedness = QtWidgets.QComboBox()
        self.handedness.addItems(["right", "left"])
        self.notes = QtWidgets.QLineEdit()
        f.addRow("id", self.subject_name)
        f.addRow("height", self.height)
        f.addRow("handedness", self.handedness)
        f.addRow("notes", self.notes)
        v.addWidget(subj)
        ses = QtWidgets.QGroupBox("Session")
        f = QtWidgets.QFormLayout(ses)
        self.reps = QtWidgets.QSpinBox()
        self.reps.setRange(1, 100)
        self.seed = QtWidgets.QSpinBox()
        self.seed.setRange(0, 1_000_000)
        self.blade = QtWidgets.QDoubleSpinBox()
        self.blade.setRange(0.3, 2.0)
        self.blade.setSingleStep(0.05)
        self.blade.setSuffix(" m")
        self.out_path = QtWidgets.QLineEdit()
        browse = QtWidgets.QToolButton()
        browse.setText("…")
        browse.clicked.connect(self.choose_file)
        file_row = QtWidgets.QHBoxLayout()
        file_row.addWidget(self.out_path)
        file_row.addWidget(browse)
        f.addRow("takes per class", self.reps)
        f.addRow("seed", self.seed)
        f.addRow("blade", self.blade)
        f.addRow("file", file_row)
        v.addWidget(ses)
        buttons = QtWidgets.QGridLayout()
        self.start_button = QtWidgets.QPushButton("Start (Ctrl+Return)")
        self.pause_button = QtWidgets.QPushButton("Pause (P)")
        self.redo_button = QtWidgets.QPushButton("Redo last (R)")
        self.stop_button = QtWidgets.QPushButton("Stop (Esc)")
        self.start_button.clicked.connect(self.start)
        self.pause_button.clicked.connect(self.toggle_pause)
        self.redo_button.clicked.connect(self.model.redo)
        self.stop_button.clicked.connect(self.stop)
        buttons.addWidget(self.start_button, 0, 0, 1, 2)
        buttons.addWidget(self.pause_button, 1, 0)
        buttons.addWidget(self.redo_button, 1, 1)
        buttons.addWidget(self.stop_button, 2, 0, 1, 2)
        v.addLayout(buttons)
        self.error = QtWidgets.QLabel()
        self.error.setWordWrap(True)
        self.error.setStyleSheet("color: #ff7060;")
        v.addWidget(self.error)
        v.addStretch(1)
        return box

    def _shortcuts(self) -> None:
        for keys, slot in (("Ctrl+Return", self.start), ("P", self.toggle_pause), ("R", self.model.redo),
                           ("Esc", self.stop)):
            sc = QtGui.QShortcut(QtGui.QKeySequence(keys), self)
            sc.setContext(QtCore.Qt.ShortcutContext.WidgetWithChildrenShortcut)
            sc.activated.connect(slot)

    def _refresh_form_from_model(self) -> None:
        m = self.model
        i = self.source.findData(m.source)
        if i >= 0:
            self.source.setCurrentIndex(i)
        self._source_changed()
        s, c = m.subject, m.config
        self.subject_name.setText(s.name)
        self.height.setValue(s.height_m)
        self.handedness.setCurrentText(s.handedness)
        self.notes.setText(s.notes)
        self.reps.setValue(c.reps)
        self.seed.setValue(c.seed)
        self.blade.setValue(c.blade_m)
        self.out_path.setText(str(m.out_path) if m.out_path else default_out_path(s.name))
        self.hid_button.setText(m.hid_button or "")

    def _source_changed(self) -> None:
        item = self.source.model().item(self.source.currentIndex())
        reason = item.data(QtCore.Qt.ItemDataRole.UserRole + 1) if item is not None else ""
        self.source_reason.setText(reason or "")
        self.source_reason.setVisible(bool(reason))

    def choose_file(self) -> None:
        path, _ = QtWidgets.QFileDialog.getSaveFileName(self, "Record into", self.out_path.text(),
                                                        "Gestures files (*.h5)")
        if path:
            self.out_path.setText(path if path.endswith(".h5") else path + ".h5")

    def refresh_usb(self) -> None:
        self.usb.setText(self.model.usb_report())

    def apply_form(self) -> None:
        """Push the form into the model; raises ``ToucheError`` with what is wrong."""
        m = self.model
        source = self.source.currentData()
        option = self.source_option.text().strip()
        options = dict(m.options) if source == m.source else {}
        if source == "replay":
            if not option and "path" not in options:
                raise SessionError("replay needs a gestures file (option)")
            if option:
                options["path"] = option
        elif source == "udp" and option:
            if not option.isdigit():
                raise SessionError(f"udp option must be a port number, not {option!r}")
            options["port"] = int(option)
        m.set_source(source, **options)
        m.hid_button = self.hid_button.text().strip() or None
        m.set_subject(Subject(name=self.subject_name.text().strip(), height_m=self.height.value(),
                              handedness=self.handedness.currentText(), notes=self.notes.text()))
        c = m.config
        m.set_config(SessionConfig(**{**c.__dict__, "reps": self.reps.value(), "seed": self.seed.value(),
                                      "blade_m": self.blade.value()}))
        text = self.out_path.text().strip()
        if not text:
            raise SessionError("choose the file to record into")
        m.out_path = Path(text)

    # --- actions -----------------------------------------------------------------------------------
    def start(self) -> None:
        if self.model.running:
            return
        try:
            self.apply_form()
            self.model.start()
        except ToucheError as e:
            self.error.setText(str(e))
            return
        self.error.setText("")
        self.takes_list.clear()
        self.plots.clear()
        self.timer.start()

    def toggle_pause(self) -> None:
        if self.model.status.state == "paused":
            self.model.resume()
        else:
            self.model.pause()

    def stop(self) -> None:
        self.model.stop()
        self.timer.stop()
        self.model.poll()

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
        if "frames" in changed:
            self._show_frames()
        if model.status.state in ("finished", "error") and self.timer.isActive() and not model.running:
            self.timer.stop()  # polled until the sampler process has gone, so Start is enabled again
            if model.status.state == "finished" and Path(self.out_path.text().strip()) == model.out_path:
                self.out_path.setText(default_out_path(model.subject.name))  # ready for the next session

    def _show_status(self) -> None:
        st = self.model.status
        label = st.prompted or (st.next if st.state in ("gap", "countdown", "rest") else 0)
        name = CLASSES[label].replace("_", "-") if label else ""
        self.prompt.set_prompt(label, name, active=st.state in ("prompt", "take"))
        text = STATE_TEXT.get(st.state, st.state)
        if st.state in ("countdown", "rest", "gap") and st.seconds_left > 0:
            text += f"  {st.seconds_left:.0f} s" if st.state != "gap" else ""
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

    def _show_takes(self) -> None:
        self.takes_list.clear()
        for k in self.model.takes[-50:][::-1]:
            flags = f"  flags {k['flags']}" if k["flags"] else ""
            self.takes_list.addItem(f"#{k['index'] + 1}  {CLASSES[k['label']]} (asked {CLASSES[k['prompted']]})"
                                    f"  {(k['stop'] - k['start']) / 90:.2f} s{flags}")

    def _show_frames(self) -> None:
        data = self.model.latest(int(self.plots.window_s * 90) + 2)
        if data is None or len(data["t"]) == 0:
            return
        upper_key = "right" if self.model.subject.handedness == "right" else "left"
        if self.scene is not None:
            head, left, right = data["head"][-1], data["left"][-1], data["right"][-1]
            blade = blade_from_controller(data[upper_key][-1], self.model.config.blade_m)
            tracked = tuple(bool(x) for x in data["tracked"][-1] > 0.5)
            self.scene.show_devices(head, left, right, blade=blade, tracked=tracked)
        self.plots.set_data(data["t"], {
            "upper hand (m)": data[upper_key][:, :3],
            "head (m)": data["head"][:, :3],
            "button / label": np.column_stack([data["button"], data["label"] / 8.0]),
        })
