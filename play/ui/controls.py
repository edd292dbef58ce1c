"""The Play page's controls: models, preset and the four live parameters, the player, the fight.

``PlayControls`` shows a :class:`play.session.PlaySession`'s choices. The preset picker and the
sliders act at once (live while a fight runs); the rest (models, player, seed, length, the
recording) is pushed with :meth:`PlayControls.apply` when a fight starts and is fixed while it
runs (:meth:`PlayControls.set_running`).
"""

from __future__ import annotations

import math
from pathlib import Path

from PySide6 import QtCore, QtWidgets

from play.hud import PARAMS
from play.presets import BUILTIN, load_preset
from play.session import PlaySession
from touche import ToucheError
from touche.ui.forms import REASON_ROLE, bare_column, reason_label, sources_combo, tip, with_chooser

PRESET_TEXT = {"A": "A aggressive", "D": "D defensive", "C": "C control"}
CUSTOM = "custom"
# parameter -> (label, maximum of the slider, step, unit, what it does)
SLIDERS = {
    "attack_rate": ("attack rate", 2.0, 0.05, "/s", "RandomTimer: attacks per second of Defend"),
    "p_counter": ("counter", 1.0, 0.05, "", "probability of a counterattack when a strike of the player ends"),
    "reaction_time": ("reaction", 1.0, 0.01, "s", "mean delay of a counterattack after the player's strike"),
    "p_abort": ("abort", 1.0, 0.05, "", "probability of aborting an attack when the player starts a strike"),
}
PLAYER_SPEC = {"sparring": "simulated", "replay": "replay:", "udp": "udp:", "openvr": "openvr"}
PLAYER_HINT = {"replay": "gestures or fight file (FILE.h5[:STREAM])", "udp": "port (default 27015)"}
FIGHT_FILTER = "Fight files (*.h5);;All files (*)"
PRESET_FILTER = "Fight presets (*.json);;All files (*)"


class ParamSlider(QtWidgets.QWidget):
    """A labelled slider over one planner parameter (float, in steps); ``moved`` on user input."""

    moved = QtCore.Signal(str, float)

    def __init__(self, name: str, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        label, top, self.step, self.unit, what = SLIDERS[name]
        self.name = name
        self.setToolTip(what)
        row = QtWidgets.QHBoxLayout(self)
        row.setContentsMargins(0, 0, 0, 0)
        self.label = QtWidgets.QLabel(label)
        self.label.setMinimumWidth(62)
        self.slider = QtWidgets.QSlider(QtCore.Qt.Orientation.Horizontal)
        self.slider.setObjectName(f"slider_{name}")
        self.slider.setRange(0, round(top / self.step))
        self.value_label = QtWidgets.QLabel()
        self.value_label.setMinimumWidth(48)
        self.value_label.setAlignment(QtCore.Qt.AlignmentFlag.AlignRight | QtCore.Qt.AlignmentFlag.AlignVCenter)
        row.addWidget(self.label)
        row.addWidget(self.slider, 1)
        row.addWidget(self.value_label)
        self.slider.valueChanged.connect(self._changed)

    @property
    def value(self) -> float:
        return round(self.slider.value() * self.step, 6)

    def set_value(self, value: float) -> None:
        """Show ``value`` without telling anyone (the slider grows for a preset beyond its range)."""
        ticks = round(float(value) / self.step)
        self.slider.blockSignals(True)
        if ticks > self.slider.maximum():
            self.slider.setMaximum(ticks)
        self.slider.setValue(ticks)
        self.slider.blockSignals(False)
        self._show(float(value))

    def _changed(self, _ticks: int) -> None:
        self._show(self.value)
        self.moved.emit(self.name, self.value)

    def _show(self, value: float) -> None:
        self.value_label.setText(f"{value:.2f}{(' ' + self.unit) if self.unit else ''}")


class PlayControls(QtWidgets.QWidget):
    """The form of the Play page (see the module docstring)."""

    #: a one-line problem the page shows (a bad preset file, a value out of range)
    problem = QtCore.Signal(str)
    #: the user asked to replay a recorded fight (its path)
    replayRequested = QtCore.Signal(str)

    def __init__(self, session: PlaySession, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.session = session
        self.setMaximumWidth(330)
        _, v = bare_column(self)
        self._fixed = [self._models_box(), self._player_box(), self._fight_box()]  # fixed while a fight runs
        for box in (self._fixed[0], self._preset_box(), *self._fixed[1:]):
            v.addWidget(box)
        v.addStretch(1)
        self.refresh()

    # --- building ------------------------------------------------------------------------
    def _models_box(self) -> QtWidgets.QGroupBox:
        box = QtWidgets.QGroupBox("Models")
        f = QtWidgets.QFormLayout(box)
        self.run = tip(QtWidgets.QLineEdit(), "a run folder holding both models (touche train all --out RUN, or the "
                        "Train page's run): the gesture recogniser and the defence model")
        self.run.setPlaceholderText("run folder")
        self.run.editingFinished.connect(self._run_edited)
        self.mocap = tip(QtWidgets.QLineEdit(), "the mocap file with the character's attack, walk and idle clips "
                          "(a train-all run names the one it trained on)")
        self.mocap.setPlaceholderText("mocap .h5")
        self.models_info = QtWidgets.QLabel()
        self.models_info.setWordWrap(True)
        self.models_info.setStyleSheet("color: #a0a8b8; font-size: 8pt;")
        f.addRow("run", with_chooser(self.run, "choose a run folder", self.choose_run))
        f.addRow("mocap", with_chooser(self.mocap, "choose the mocap file", self.choose_mocap))
        f.addRow(self.models_info)
        return box

    def _preset_box(self) -> QtWidgets.QGroupBox:
        box = QtWidgets.QGroupBox("Preset and parameters (live)")
        v = QtWidgets.QVBoxLayout(box)
        row = QtWidgets.QHBoxLayout()
        self.preset = tip(QtWidgets.QComboBox(), "the paper's conditions A and D, the control C, or your own; "
                           "moving a slider makes it custom")
        self.preset.setObjectName("preset")
        for name in BUILTIN:
            self.preset.addItem(PRESET_TEXT[name], name)
            self.preset.setItemData(self.preset.count() - 1, load_preset(name).description,
                                    QtCore.Qt.ItemDataRole.ToolTipRole)
        self.preset.addItem(CUSTOM, CUSTOM)
        self.preset.activated.connect(self._preset_chosen)
        load = tip(QtWidgets.QToolButton(), "load a preset JSON file (play/presets format)")
        save = tip(QtWidgets.QToolButton(), "save the parameters as a preset JSON file")
        load.setText("Load…")
        save.setText("Save…")
        load.clicked.connect(self.choose_preset_file)
        save.clicked.connect(self.save_preset_file)
        row.addWidget(self.preset, 1)
        row.addWidget(load)
        row.addWidget(save)
        v.addLayout(row)
        self.sliders = {name: ParamSlider(name) for name in PARAMS}
        for s in self.sliders.values():
            s.moved.connect(self._slider_moved)
            v.addWidget(s)
        return box

    def _player_box(self) -> QtWidgets.QGroupBox:
        box = QtWidgets.QGroupBox("Player")
        f = QtWidgets.QFormLayout(box)
        self.player = sources_combo(self.session.players(), "who fights the character (unavailable sources say why)")
        self.player.setObjectName("player")
        self.player.currentIndexChanged.connect(self._player_changed)
        self.player_reason = reason_label()
        self.player_option = QtWidgets.QLineEdit()
        f.addRow("source", self.player)
        f.addRow(self.player_reason)
        f.addRow("option", with_chooser(self.player_option, "choose the recorded file", self.choose_player_file))
        return box

    def _fight_box(self) -> QtWidgets.QGroupBox:
        box = QtWidgets.QGroupBox("Fight")
        f = QtWidgets.QFormLayout(box)
        self.seed = tip(QtWidgets.QSpinBox(), "the seed of every random draw (planner, clips, sparring player)")
        self.seed.setRange(0, 1_000_000)
        self.length = tip(QtWidgets.QSpinBox(), "the fight's length; 0: until Stop (or the source ends)")
        self.length.setRange(0, 3600)
        self.length.setSuffix(" s")
        self.length.setSpecialValueText("until Stop")
        self.record = tip(QtWidgets.QCheckBox("record to"), "record the whole fight to a fight file (its events "
                           "go beside it as JSON lines, written as they happen)")
        self.record_path = tip(QtWidgets.QLineEdit(), "the new fight file (never written over)")
        record_row = QtWidgets.QHBoxLayout()
        record_row.addWidget(self.record)
        record_row.addLayout(with_chooser(self.record_path, "choose the fight file", self.choose_record_file), 1)
        row = QtWidgets.QHBoxLayout()  # one row: the page must fit 1000 x 700 without scrolling
        row.addWidget(self.seed)
        row.addWidget(QtWidgets.QLabel("length"))
        row.addWidget(self.length, 1)
        f.addRow("seed", row)
        f.addRow(record_row)
        return box

    # --- session -> form -----------------------------------------------------------------
    def refresh(self) -> None:
        s = self.session
        self.run.setText(str(s.run or s.gesture_run or ""))
        self.mocap.setText(str(s.mocap or ""))
        self._show_models()
        self.refresh_params()
        i = self.player.findData(s.player.partition(":")[0].replace("simulated", "sparring"))
        if i >= 0:
            self.player.setCurrentIndex(i)
        self.player_option.setText(s.player.partition(":")[2])
        self.seed.setValue(s.seed)
        self.length.setValue(int(s.seconds or 0))
        self.record.setChecked(s.record_path is not None)
        if s.record_path is not None:
            self.record_path.setText(str(s.record_path))
        self._player_changed()

    def refresh_params(self) -> None:
        s = self.session
        for name, slider in self.sliders.items():
            slider.set_value(getattr(s.params, name))
        source = s.preset_source
        if s.edited:
            key = CUSTOM
        else:
            key = source if source in BUILTIN else self._preset_file_item(source)
        self.preset.setCurrentIndex(max(0, self.preset.findData(key)))
        self.preset.setToolTip(f"{s.preset.name}: {s.preset.description}" if s.preset.description else s.preset.name)

    def _preset_file_item(self, path: str) -> str:
        if self.preset.findData(path) < 0:
            self.preset.insertItem(self.preset.count() - 1, Path(path).stem, path)  # before "custom"
        return path

    def _show_models(self) -> None:
        s = self.session
        parts = [f"gesture: {s.gesture_run or '—'}", f"defence: {s.defence_run or '— (preset C only)'}"]
        self.models_info.setToolTip("\n".join(parts))
        if s.run is not None:  # one line: the full paths are in the tooltip
            parts = [f"gesture: {s.gesture_run.relative_to(s.run).as_posix()}/",
                     f"defence: {s.defence_run.relative_to(s.run).as_posix()}/"]
            self.models_info.setText("   ".join(parts))
        else:
            self.models_info.setText("\n".join(parts))

    def set_running(self, running: bool) -> None:
        """While a fight runs its models, player and options are fixed; the preset stays live."""
        for box in self._fixed:
            box.setEnabled(not running)
        if not running:
            self._player_changed()

    # --- user input ----------------------------------------------------------------------
    def _run_edited(self) -> None:
        text = self.run.text().strip()
        if text and text != str(self.session.run or self.session.gesture_run or ""):
            self.load_run(text)

    def load_run(self, path: str) -> None:
        try:
            self.session.set_run(path)
        except ToucheError as e:
            self.problem.emit(str(e))
            return
        self.run.setText(str(self.session.run))
        self.mocap.setText(str(self.session.mocap or self.mocap.text()))
        self._show_models()

    def _preset_chosen(self, index: int) -> None:
        key = self.preset.itemData(index)
        if key == CUSTOM:
            return  # custom is what the sliders make; choosing it keeps them
        try:
            self.session.choose_preset(key)
        except ToucheError as e:
            self.problem.emit(str(e))
        self.refresh_params()

    def _slider_moved(self, name: str, value: float) -> None:
        try:
            self.session.set_param(name, value)
        except ToucheError as e:
            self.problem.emit(str(e))
        self.refresh_params()

    def _player_changed(self) -> None:
        item = self.player.model().item(self.player.currentIndex())
        reason = item.data(REASON_ROLE) if item is not None else ""
        self.player_reason.setText(reason or "")
        self.player_reason.setVisible(bool(reason))
        kind = self.player.currentData()
        self.player_option.setEnabled(kind in PLAYER_HINT)
        self.player_option.setPlaceholderText(PLAYER_HINT.get(kind, "(not used by this source)"))

    def choose_run(self) -> None:
        path = QtWidgets.QFileDialog.getExistingDirectory(self, "Run folder (both models)", self.run.text())
        if path:
            self.load_run(path)

    def choose_mocap(self) -> None:
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, "Mocap file", self.mocap.text(), "Mocap (*.h5)")
        if path:
            self.mocap.setText(path)

    def choose_player_file(self) -> None:
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, "Recorded player", self.player_option.text(),
                                                        "Gestures or fight files (*.h5);;All files (*)")
        if path:
            self.player.setCurrentIndex(self.player.findData("replay"))
            self.player_option.setText(path)

    def choose_record_file(self) -> None:
        path, _ = QtWidgets.QFileDialog.getSaveFileName(self, "Record the fight into", self.record_path.text(), FIGHT_FILTER)
        if path:
            self.record_path.setText(path if path.endswith(".h5") else path + ".h5")
            self.record.setChecked(True)

    def choose_replay(self) -> None:
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, "Replay a fight", "", FIGHT_FILTER)
        if path:
            self.replayRequested.emit(path)

    def choose_preset_file(self) -> None:
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, "Load a preset", "", PRESET_FILTER)
        if path:
            self.load_preset(path)

    def load_preset(self, path: str) -> None:
        try:
            self.session.choose_preset(path)
        except ToucheError as e:
            self.problem.emit(str(e))
        self.refresh_params()

    def save_preset_file(self) -> None:
        path, _ = QtWidgets.QFileDialog.getSaveFileName(self, "Save the preset", "", PRESET_FILTER)
        if path:
            self.save_preset(path if path.endswith(".json") else path + ".json")

    def save_preset(self, path: str) -> None:
        try:
            self.session.save_preset(path)
        except (ToucheError, OSError) as e:
            self.problem.emit(str(e))
        self.refresh_params()

    # --- form -> session -----------------------------------------------------------------
    def apply(self) -> None:
        """Push the models, the player and the fight's options into the session (ToucheError: what is wrong)."""
        s = self.session
        run = self.run.text().strip()
        if run and run != str(s.run or s.gesture_run or ""):
            s.set_run(run)
        mocap = self.mocap.text().strip()
        if mocap != str(s.mocap or ""):
            s.set_models(mocap=mocap)
        s.set_player(self._player_spec())
        s.seed = self.seed.value()
        s.seconds = float(self.length.value()) or None
        text = self.record_path.text().strip()
        if self.record.isChecked() and not text:
            raise ToucheError("choose the file to record the fight into (or untick record)")
        s.record_path = Path(text) if self.record.isChecked() else None

    def _player_spec(self) -> str:
        kind = self.player.currentData()
        option = self.player_option.text().strip()
        if kind == "replay":
            if not option:
                raise ToucheError("a replayed player needs its recorded file (option: FILE.h5[:STREAM])")
            return f"replay:{option}"
        if kind == "udp":
            if option and not option.isdigit():
                raise ToucheError(f"udp option must be a port number, not {option!r}")
            return f"udp:{option or 27015}"
        return PLAYER_SPEC[kind]


def fmt_seconds(t: float) -> str:
    """``m:ss.s`` for the time labels."""
    if not math.isfinite(t):
        return "-"
    m, s = divmod(max(0.0, t), 60.0)
    return f"{int(m)}:{s:04.1f}"
