"""The Record page's form: device, subject, session, model feedback and reference video.

``RecordForm`` shows a :class:`~collector.record_model.RecordModel`'s choices and writes them
back with :meth:`RecordForm.apply` (one-line ``ToucheError`` when something is wrong). While a
session runs the form is disabled: its values are the session's, and the page's keys (P, R,
Esc) must not go into a text field.
"""

from __future__ import annotations

import time
from pathlib import Path

from PySide6 import QtWidgets

from collector.record_model import RecordModel
from collector.session import SessionConfig, SessionError, Subject
from touche.ui.forms import REASON_ROLE, bare_column, reason_label, sources_combo, tip, with_chooser

CAMERAS = (("none", None), ("camera 0", "0"), ("camera 1", "1"), ("test pattern (no camera)", "pattern"))
HID_HINT = "VID:PID[:BYTE.BIT], e.g. 05f3:00ff:0.0"


def default_out_path(subject: str) -> str:
    """A fresh file name to suggest: ``~/touche-recordings/SUBJECT_YYYYmmdd_HHMMSS.h5``."""
    return str(Path.home() / "touche-recordings" / f"{subject}_{time.strftime('%Y%m%d_%H%M%S')}.h5")


class RecordForm(QtWidgets.QWidget):
    def __init__(self, model: RecordModel, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.model = model
        self.setMaximumWidth(340)
        _, v = bare_column(self)
        v.addWidget(self._device_box())
        v.addWidget(self._subject_box())
        v.addWidget(self._session_box())
        v.addWidget(self._model_box())
        v.addStretch(1)
        self.refresh()

    # --- building ------------------------------------------------------------------------------
    def _device_box(self) -> QtWidgets.QGroupBox:
        box = QtWidgets.QGroupBox("Device")
        f = QtWidgets.QFormLayout(box)
        self.source = sources_combo(self.model.backends(), "where poses and the button come from (unavailable backends say why)")
        self.source.currentIndexChanged.connect(self._source_changed)
        self.source_reason = reason_label()
        self.source_option = tip(QtWidgets.QLineEdit(), "replay: the gestures file to play back; udp: the port")
        self.hid_button = QtWidgets.QLineEdit()
        self.usb = QtWidgets.QLabel()
        self.usb.setWordWrap(True)
        self.usb.setStyleSheet("color: #a0a8b8; font-size: 8pt;")
        scan = tip(QtWidgets.QPushButton("Scan USB"), "list the VR hardware connected over USB (and why a headset is not seen)")
        scan.clicked.connect(lambda: self.usb.setText(self.model.usb_report()))
        f.addRow("source", self.source)
        f.addRow("", self.source_reason)
        f.addRow("option", self.source_option)
        f.addRow("HID button", self.hid_button)
        f.addRow(scan, self.usb)
        return box

    def _subject_box(self) -> QtWidgets.QGroupBox:
        box = QtWidgets.QGroupBox("Subject")
        f = QtWidgets.QFormLayout(box)
        self.subject_name = tip(QtWidgets.QLineEdit(), "the subject's id (no spaces), stored with the stream")
        self.height = tip(QtWidgets.QDoubleSpinBox(), "body height; the virtual player's eye height and reach follow it")
        self.height.setRange(1.0, 2.4)
        self.height.setSingleStep(0.01)
        self.height.setSuffix(" m")
        self.handedness = tip(QtWidgets.QComboBox(), "the upper hand on the hilt: its controller carries the blade")
        self.handedness.addItems(["right", "left"])
        self.notes = tip(QtWidgets.QLineEdit(), "free notes stored with the stream")
        for label, w in (("id", self.subject_name), ("height", self.height), ("handedness", self.handedness),
                         ("notes", self.notes)):
            f.addRow(label, w)
        return box

    def _session_box(self) -> QtWidgets.QGroupBox:
        box = QtWidgets.QGroupBox("Session")
        f = QtWidgets.QFormLayout(box)
        self.reps = tip(QtWidgets.QSpinBox(), "good takes asked of each of the 8 classes")
        self.reps.setRange(1, 100)
        self.seed = tip(QtWidgets.QSpinBox(), "seed of the prompt order (and of the virtual player)")
        self.seed.setRange(0, 1_000_000)
        self.blade = tip(QtWidgets.QDoubleSpinBox(), "blade length, from the upper controller along its -Z")
        self.blade.setRange(0.3, 2.0)
        self.blade.setSingleStep(0.05)
        self.blade.setSuffix(" m")
        self.camera = tip(QtWidgets.QComboBox(), "a webcam reference video recorded beside the file (NAME.video.mp4), "
                           "each frame timed on the sampler's clock; the test pattern draws its own frames")
        for text, value in CAMERAS:
            self.camera.addItem(text, value)
        self.out_path = tip(QtWidgets.QLineEdit(), "the new gestures file (never written over)")
        file_row = with_chooser(self.out_path, "choose the file", self.choose_file)
        self.replay_hint = QtWidgets.QLabel("Replay: the prompts follow the replayed takes; takes per class and "
                                            "seed are not used")
        self.replay_hint.setWordWrap(True)
        self.replay_hint.setStyleSheet("color: #a0c0e0;")
        for label, w in (("takes per class", self.reps), ("seed", self.seed), ("blade", self.blade),
                         ("reference video", self.camera)):
            f.addRow(label, w)
        f.addRow("file", file_row)
        f.addRow(self.replay_hint)
        return box

    def _model_box(self) -> QtWidgets.QGroupBox:
        box = QtWidgets.QGroupBox("Recogniser (optional)")
        f = QtWidgets.QFormLayout(box)
        self.run = tip(QtWidgets.QLineEdit(), "a gesture recogniser run folder (touche train gesture --out RUN): "
                        "it judges every take while you record")
        self.run.setPlaceholderText("run folder, e.g. runs/gesture")
        row = with_chooser(self.run, "choose a run folder", self.choose_run)
        self.weak = tip(QtWidgets.QCheckBox("record more of the weak classes"),
                         "a good take the model does not recognise asks one more take of its class, at the end")
        self.weak_extra = tip(QtWidgets.QSpinBox(), "at most this many extra takes per class")
        self.weak_extra.setRange(1, 20)
        self.weak_extra.setPrefix("up to ")
        self.weak_extra.setSuffix(" more per class")
        f.addRow("run", row)
        f.addRow(self.weak)
        f.addRow("", self.weak_extra)
        return box

    # --- model -> form -------------------------------------------------------------------------
    def refresh(self) -> None:
        m = self.model
        i = self.source.findData(m.source)
        if i >= 0:
            self.source.setCurrentIndex(i)
        s, c = m.subject, m.config
        self.subject_name.setText(s.name)
        self.height.setValue(s.height_m)
        self.handedness.setCurrentText(s.handedness)
        self.notes.setText(s.notes)
        self.reps.setValue(c.reps)
        self.seed.setValue(c.seed)
        self.blade.setValue(c.blade_m)
        self.weak.setChecked(c.more_of_weak > 0)
        self.weak_extra.setValue(max(1, c.more_of_weak))
        self.camera.setCurrentIndex(max(0, self.camera.findData(m.video)))
        self.out_path.setText(str(m.out_path) if m.out_path else default_out_path(s.name))
        self.hid_button.setText(m.hid_button or "")
        self.run.setText(m.recognizer or "")
        self._source_changed()

    def _source_changed(self) -> None:
        item = self.source.model().item(self.source.currentIndex())
        reason = item.data(REASON_ROLE) if item is not None else ""
        self.source_reason.setText(reason or "")
        self.source_reason.setVisible(bool(reason))
        source = self.source.currentData()
        hid = source == "hid"
        self.hid_button.setPlaceholderText(f"{HID_HINT} (required)" if hid else f"{HID_HINT} (optional)")
        self.hid_button.setToolTip("the button box or pedal that is the gesture button"
                                   + (": needed by the hid source" if hid else ", in place of the device's own button"))
        self.source_option.setPlaceholderText({"replay": "gestures file to replay", "udp": "port (default 27015)"}
                                              .get(source, "(not used by this source)"))
        replay = source == "replay"
        self.replay_hint.setVisible(replay)
        self.reps.setEnabled(not replay)
        self.seed.setEnabled(not replay)

    def set_running(self, running: bool) -> None:
        for child in self.findChildren(QtWidgets.QGroupBox):
            child.setEnabled(not running)
        if not running:
            self._source_changed()

    def choose_file(self) -> None:
        path, _ = QtWidgets.QFileDialog.getSaveFileName(self, "Record into", self.out_path.text(), "Gestures files (*.h5)")
        if path:
            self.out_path.setText(path if path.endswith(".h5") else path + ".h5")

    def choose_run(self) -> None:
        path = QtWidgets.QFileDialog.getExistingDirectory(self, "Gesture recogniser run folder", self.run.text())
        if path:
            self.run.setText(path)

    # --- form -> model -------------------------------------------------------------------------
    def apply(self) -> None:
        """Push the form into the model; raises ``ToucheError`` with what is wrong."""
        m = self.model
        source = self.source.currentData()
        m.set_source(source, **self._options(source))
        m.hid_button = self._hid_button(source)
        m.set_subject(Subject(name=self.subject_name.text().strip(), height_m=self.height.value(),
                              handedness=self.handedness.currentText(), notes=self.notes.text()))
        c = m.config
        m.set_config(SessionConfig(**{**c.__dict__, "reps": self.reps.value(), "seed": self.seed.value(),
                                      "blade_m": self.blade.value(),
                                      "more_of_weak": self.weak_extra.value() if self.weak.isChecked() else 0}))
        run = self.run.text().strip() or None
        if run != m.recognizer:
            m.set_recognizer(run)
        m.video = self.camera.currentData()
        text = self.out_path.text().strip()
        if not text:
            raise SessionError("choose the file to record into")
        m.out_path = Path(text)

    def _options(self, source: str) -> dict:
        m = self.model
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
        return options

    def _hid_button(self, source: str) -> str | None:
        from collector.devices.hid import parse_button_spec

        text = self.hid_button.text().strip()
        if source == "hid" and not text:
            raise SessionError(f"the hid source needs the HID button that is the gesture button ({HID_HINT})")
        if text:
            parse_button_spec(text)  # a malformed id fails here, with the expected form
        return text or None
