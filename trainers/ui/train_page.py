"""``TrainPage``: the view of :class:`trainers.all.session.TrainSession` (one-click training).

Left: the datasets (recent files, a summary of what each holds), the preset, augmentation,
device and seed, the runs folder, and Train / Cancel / Resume. Middle, in tabs: **Progress**
(one row per stage with its bar, step, steps per second and ETA; the loss and validation
curves of both trainers, drawn from the job's events), **Results** (the metrics beside the
paper's, the Figure 3 and Figure 5 plots, Open report, Play this run) and **Runs** (the runs
of the folder with their main metrics). The page reads the session and forwards user input;
torch never comes near this process (the session starts the run as a worker job).
"""

from __future__ import annotations

from pathlib import Path

from PySide6 import QtCore, QtGui, QtWidgets

from touche.ui.page import Page
from trainers.all.session import TRAINING, TrainSession
from trainers.ui.panels import CurvesPanel, ResultsCard, RunsTable, StageTable

FILTER = "Touché datasets (*.h5);;All files (*)"
MAX_RECENT = 8
KINDS = {"gestures": "Gestures", "mocap": "Mocap"}


def page_settings() -> QtCore.QSettings:
    """The studio's settings file (the same one the shell keeps its recent files in)."""
    return QtCore.QSettings(QtCore.QSettings.Format.IniFormat, QtCore.QSettings.Scope.UserScope, "touche", "studio")


class TrainPage(Page):
    def __init__(self, session: TrainSession, parent: QtWidgets.QWidget | None = None,
                 store: QtCore.QSettings | None = None) -> None:
        super().__init__(parent)
        self.session = session
        self.store = store or page_settings()
        folder = self.store.value("train/runs_folder")
        if folder:
            session.set_runs_folder(str(folder))
        root = QtWidgets.QHBoxLayout(self)
        split = QtWidgets.QSplitter(QtCore.Qt.Orientation.Horizontal)
        root.addWidget(split)
        split.addWidget(self._build_left())
        self.tabs = QtWidgets.QTabWidget()
        self.stage_table = StageTable()
        self.curves = CurvesPanel()
        progress = QtWidgets.QWidget()
        pv = QtWidgets.QVBoxLayout(progress)
        pv.addWidget(self.stage_table, 2)
        pv.addWidget(self.curves, 5)
        self.results = ResultsCard()
        self.runs_table = RunsTable()
        self.tabs.addTab(progress, "Progress")
        self.tabs.addTab(self.results, "Results")
        self.tabs.addTab(self.runs_table, "Runs")
        split.addWidget(self.tabs)
        split.setSizes([340, 1000])
        self.results.open_report.clicked.connect(self._open_report)
        self.results.play.clicked.connect(self._play)
        self.runs_table.opened.connect(self._open_run)
        self.timer = QtCore.QTimer(self)
        self.timer.setInterval(100)
        self.timer.timeout.connect(self.session.poll)
        session.subscribe(self._on_event)
        self._refresh_datasets()
        self._refresh_buttons()
        self.runs_table.show_runs(session.runs())

    # --- building ----------------------------------------------------------------------------
    def _build_left(self) -> QtWidgets.QWidget:
        left = QtWidgets.QWidget()
        lv = QtWidgets.QVBoxLayout(left)
        self.pickers: dict[str, QtWidgets.QComboBox] = {}
        self.summaries: dict[str, QtWidgets.QLabel] = {}
        for kind, title in KINDS.items():
            box = QtWidgets.QGroupBox(title)
            bv = QtWidgets.QVBoxLayout(box)
            row = QtWidgets.QHBoxLayout()
            combo = QtWidgets.QComboBox()
            combo.setEditable(False)
            combo.setSizeAdjustPolicy(QtWidgets.QComboBox.SizeAdjustPolicy.AdjustToMinimumContentsLengthWithIcon)
            combo.addItems(self._recent(kind))
            combo.setCurrentIndex(-1)
            combo.textActivated.connect(lambda path, k=kind: self._choose(k, path))
            browse = QtWidgets.QPushButton("Browse…")
            browse.clicked.connect(lambda _=False, k=kind: self._browse(k))
            row.addWidget(combo, 1)
            row.addWidget(browse)
            bv.addLayout(row)
            summary = QtWidgets.QLabel("no file chosen")
            summary.setWordWrap(True)
            bv.addWidget(summary)
            self.pickers[kind], self.summaries[kind] = combo, summary
            lv.addWidget(box)
        lv.addWidget(self._build_options())
        self.train_button = QtWidgets.QPushButton("Train")
        self.train_button.setToolTip("augment, train both models, evaluate, export and report, as one run")
        self.cancel_button = QtWidgets.QPushButton("Cancel")
        self.cancel_button.setToolTip("stop after a checkpoint of the step in hand; Resume goes on from there")
        self.resume_button = QtWidgets.QPushButton("Resume")
        self.resume_button.setToolTip("go on with the last run (or the one chosen in Runs) from where it stopped")
        self.train_button.clicked.connect(self._train)
        self.cancel_button.clicked.connect(self.session.cancel)
        self.resume_button.clicked.connect(self._resume)
        row = QtWidgets.QHBoxLayout()
        for b in (self.train_button, self.cancel_button, self.resume_button):
            row.addWidget(b)
        lv.addLayout(row)
        self.message = QtWidgets.QLabel("")
        self.message.setWordWrap(True)
        lv.addWidget(self.message)
        lv.addStretch(1)
        return left

    def _build_options(self) -> QtWidgets.QGroupBox:
        box = QtWidgets.QGroupBox("Settings")
        form = QtWidgets.QFormLayout(box)
        s = self.session
        self.preset_box = QtWidgets.QComboBox()
        self.preset_box.addItems(["quick", "paper", "smoke"])
        self.preset_box.setCurrentText(s.preset)
        self.augment_box = QtWidgets.QSpinBox()
        self.augment_box.setRange(0, 20)
        self.augment_box.setValue(s.augment)
        self.augment_box.setToolTip("perturbed copies of each gesture stream (skipped when the file holds copies already)")
        self.device_box = QtWidgets.QComboBox()
        self.device_box.addItems(["cpu", "cuda"])
        self.device_box.setCurrentText(s.device)
        self.seed_box = QtWidgets.QSpinBox()
        self.seed_box.setRange(0, 1_000_000)
        self.runs_label = QtWidgets.QLabel(str(s.runs_folder))
        self.runs_label.setWordWrap(True)
        runs_button = QtWidgets.QPushButton("Runs folder…")
        runs_button.clicked.connect(self._browse_runs)
        form.addRow("preset", self.preset_box)
        form.addRow("augment ×", self.augment_box)
        form.addRow("device", self.device_box)
        form.addRow("seed", self.seed_box)
        form.addRow(runs_button, self.runs_label)
        self.preset_box.currentTextChanged.connect(lambda v: s.set_options(preset=v))
        self.augment_box.valueChanged.connect(lambda v: s.set_options(augment=v))
        self.device_box.currentTextChanged.connect(lambda v: s.set_options(device=v))
        self.seed_box.valueChanged.connect(lambda v: s.set_options(seed=v))
        return box

    # --- session events ----------------------------------------------------------------------
    def _on_event(self, event: str) -> None:
        s = self.session
        if event == "datasets":
            self._refresh_datasets()
        elif event in ("stage", "progress"):
            self.stage_table.show_stages(s.stages)
        elif event == "curves":
            self.curves.show_curves(s.curves)
        elif event == "running":
            self._refresh_buttons()
        elif event == "result":
            self.results.show_summary(s.summary, s.plot_paths(), s.run)
            self.tabs.setCurrentWidget(self.results)
            self.statusMessage.emit(f"training run {s.run} finished", 10000)
        elif event == "runs":
            self.runs_label.setText(str(s.runs_folder))
            self.runs_table.show_runs(s.runs())
        elif event == "error":
            self._say(s.last_error, error=True)
            self.errorRaised.emit(s.last_error)

    def _refresh_datasets(self) -> None:
        for kind in KINDS:
            path = getattr(self.session, kind)
            self.summaries[kind].setText(f"{Path(path).name}: {self.session.descriptions[kind]}" if path else "no file chosen")
            if path:
                self.pickers[kind].setCurrentText(path)
        self._refresh_buttons()

    def _refresh_buttons(self) -> None:
        s = self.session
        running = s.running
        self.train_button.setEnabled(not running and bool(s.gestures and s.mocap))
        self.cancel_button.setEnabled(running)
        self.resume_button.setEnabled(not running and (s.run is not None or self.runs_table.selected() is not None))
        if running:
            self.timer.start()
            self._say(f"training into {s.run} …")
            self.statusMessage.emit(f"training into {s.run}", 0)
        else:
            self.timer.stop()
            if s.state in ("cancelled", "finished"):
                self._say(f"run {s.state}: {s.run}" + (" (Resume goes on from the last checkpoint)" if s.state == "cancelled" else ""))
            self.runs_table.show_runs(s.runs())
        self.stateChanged.emit()

    def _say(self, text: str, *, error: bool = False) -> None:
        self.message.setStyleSheet("color: #e07060;" if error else "")
        self.message.setText(text)

    # --- user input --------------------------------------------------------------------------
    def _choose(self, kind: str, path: str) -> None:
        if path and self.session.set_dataset(kind, path):
            self._remember(kind, path)

    def _browse(self, kind: str) -> None:
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, f"{KINDS[kind]} dataset", "", FILTER)
        if path:
            self._choose(kind, path)

    def _browse_runs(self) -> None:
        folder = QtWidgets.QFileDialog.getExistingDirectory(self, "Runs folder", str(self.session.runs_folder))
        if folder:
            self.store.setValue("train/runs_folder", folder)
            self.session.set_runs_folder(folder)

    def _recent(self, kind: str) -> list[str]:
        value = self.store.value(f"train/recent_{kind}", [])
        return [str(v) for v in ([value] if isinstance(value, str) else value or [])]

    def _remember(self, kind: str, path: str) -> None:
        p = str(Path(path).resolve())
        recent = [p] + [r for r in self._recent(kind) if r != p][: MAX_RECENT - 1]
        self.store.setValue(f"train/recent_{kind}", recent)
        combo = self.pickers[kind]
        combo.blockSignals(True)
        combo.clear()
        combo.addItems(recent)
        combo.setCurrentText(p)
        combo.blockSignals(False)

    def _train(self) -> None:
        self.curves.show_curves(self.session.curves)
        if self.session.start():
            self.tabs.setCurrentIndex(0)

    def _resume(self) -> None:
        chosen = self.runs_table.selected()
        if self.session.resume(chosen):
            self.tabs.setCurrentIndex(0)

    def _open_run(self, run: str) -> None:
        self.session.open_run(run)
        self._refresh_buttons()

    def _open_report(self) -> None:
        path = self.session.report_path()
        if path is not None:
            QtGui.QDesktopServices.openUrl(QtCore.QUrl.fromLocalFile(str(path)))

    def _play(self) -> None:
        if self.session.run is not None:
            self.openRequested.emit("Play", str(self.session.run))

    # --- the shell's questions ---------------------------------------------------------------
    def busy_reason(self) -> str:
        return "a training run is going on" if self.session.running else ""

    def stop_work(self) -> None:
        self.session.close()

    def shutdown(self) -> None:
        self.timer.stop()
        self.session.close()

    def curve_points(self) -> dict[str, int]:
        """How many points each trainer's curves hold (tests, status)."""
        return {m: self.session.curves[m].points() for m in TRAINING}

