"""The Train page's panels: the stages, the live curves, the results card, the runs table.

Each shows what it is handed (plain values from the session) and keeps no state of its own.
The curves follow pyqtgraph's scrolling-plots pattern: data arrive from the job's events on
the GUI timer and only ``setData`` is called, with peak downsampling and clipping to the view.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pyqtgraph as pg
from PySide6 import QtCore, QtGui, QtWidgets

from trainers.all.session import Curves, StageView

COLORS = ((90, 140, 240), (230, 90, 80), (90, 200, 110), (230, 180, 60), (170, 110, 220))
# validation figures drawn for each trainer (the others stay in the log): those on the loss's
# scale beside the training loss, the others in the validation plot
LOSS_KEYS = {"gesture": (), "defence": ("sse",)}
VAL_KEYS = {"gesture": ("mid_accuracy", "frame_accuracy", "progress_mae"),
            "defence": ("rollout_pose_difference",)}
TITLES = {"gesture": "recogniser", "defence": "defence model"}
# the results card's metrics with a figure in the paper: (model, key in summary["paper"])
PAPER_KEYS = {"mid_accuracy": ("gesture", "mid_accuracy"), "pose_difference_mean": ("defence", "mean"),
              "pose_difference_median": ("defence", "median")}


def _duration(s: float | None) -> str:
    if s is None:
        return "—"
    m, sec = divmod(int(round(s)), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{sec:02d}" if h else f"{m}:{sec:02d}"


class StageTable(QtWidgets.QTableWidget):
    """One row per stage: state, a progress bar, step of steps, steps per second, ETA / time."""

    COLUMNS = ("stage", "state", "progress", "step", "steps/s", "ETA / time")

    def __init__(self) -> None:
        super().__init__(0, len(self.COLUMNS))
        self.setHorizontalHeaderLabels(list(self.COLUMNS))
        self.verticalHeader().setVisible(False)
        self.setEditTriggers(QtWidgets.QAbstractItemView.EditTrigger.NoEditTriggers)
        self.horizontalHeader().setSectionResizeMode(0, QtWidgets.QHeaderView.ResizeMode.Stretch)
        self.bars: dict[str, QtWidgets.QProgressBar] = {}

    def show_stages(self, stages: dict[str, StageView]) -> None:
        if list(self.bars) != list(stages):
            self.setRowCount(len(stages))
            self.bars = {}
            for row, st in enumerate(stages.values()):
                bar = QtWidgets.QProgressBar()
                bar.setRange(0, 1000)
                self.setCellWidget(row, 2, bar)
                self.bars[st.name] = bar
        for row, st in enumerate(stages.values()):
            self._row(row, st)

    def _row(self, row: int, st: StageView) -> None:
        done = st.state in ("done", "skipped")
        frac = 1.0 if done else (st.step / st.steps if st.steps else 0.0)
        bar = self.bars[st.name]
        busy = st.state == "running" and not st.steps  # a stage without steps (evaluation, export)
        bar.setRange(0, 0 if busy else 1000)
        bar.setValue(int(round(1000 * min(max(frac, 0.0), 1.0))))
        unit = st.unit if st.unit.endswith("s") else st.unit + "s"
        step = f"{st.step:,.0f} / {st.steps:,.0f} {unit}" if st.steps else ""
        rate = f"{st.steps_per_s:.1f}" if st.steps_per_s and not done else ""
        when = (f"{_duration(st.seconds)}" if done else f"ETA {_duration(st.eta_s)}" if st.eta_s is not None else "")
        state = st.state + (f" ({st.note})" if st.note else "")
        for col, text in ((0, st.title), (1, state), (3, step), (4, rate), (5, when)):
            item = self.item(row, col)
            if item is None:
                self.setItem(row, col, QtWidgets.QTableWidgetItem(text))
            elif item.text() != text:
                item.setText(text)


class CurvesPanel(QtWidgets.QWidget):
    """Per trainer: the training loss (log scale) and the validation figures, against the step."""

    def __init__(self) -> None:
        super().__init__()
        grid = QtWidgets.QGridLayout(self)
        self.loss: dict[str, pg.PlotDataItem] = {}
        self.held: dict[str, dict[str, pg.PlotDataItem]] = {}
        self.val: dict[str, dict[str, pg.PlotDataItem]] = {}
        self.plots: list[pg.PlotWidget] = []
        for col, model in enumerate(VAL_KEYS):
            lp = self._plot(f"{TITLES[model]}: training loss", log=True)
            self.loss[model] = self._curve(lp, COLORS[0], "loss")
            self.held[model] = {k: self._curve(lp, COLORS[3 + i], f"held-out {k}", symbol="o") for i, k in enumerate(LOSS_KEYS[model])}
            vp = self._plot(f"{TITLES[model]}: validation")
            self.val[model] = {k: self._curve(vp, COLORS[i + 1], k, symbol="o") for i, k in enumerate(VAL_KEYS[model])}
            grid.addWidget(lp, 0, col)
            grid.addWidget(vp, 1, col)

    def _plot(self, title: str, log: bool = False) -> pg.PlotWidget:
        p = pg.PlotWidget(title=title)
        p.setLabel("bottom", "step")
        p.addLegend(offset=(5, 5))
        p.setLogMode(y=log)
        p.showGrid(x=True, y=True, alpha=0.2)
        self.plots.append(p)
        return p

    def _curve(self, plot: pg.PlotWidget, color, name: str, symbol: str | None = None) -> pg.PlotDataItem:
        c = plot.plot(pen=pg.mkPen(color, width=1.5), name=name, symbol=symbol, symbolSize=5, symbolBrush=color)
        c.setDownsampling(auto=True, method="peak")
        c.setClipToView(True)
        return c

    def show_curves(self, curves: dict[str, Curves]) -> None:
        for model, c in curves.items():
            xs, ys = c.loss
            self.loss[model].setData(xs, ys)
            for key, item in (*self.held[model].items(), *self.val[model].items()):
                vx, vy = c.val.get(key, ([], []))
                item.setData(vx, vy)


class ResultsCard(QtWidgets.QWidget):
    """The end of a run: its metrics beside the paper's, the Figure 3 and 5 plots, the actions."""

    ROWS = (("recogniser mid accuracy", "gesture", "mid_accuracy", "{:.3f}"),
            ("recogniser frame accuracy", "gesture", "frame_accuracy", "{:.3f}"),
            ("recogniser events F1", "gesture", "event_f1", "{:.3f}"),
            ("defence D mean (m²)", "defence", "pose_difference_mean", "{:.3f}"),
            ("defence D median (m²)", "defence", "pose_difference_median", "{:.3f}"),
            ("defence blade contact", "defence", "blade_contact_rate", "{:.2f}"))
    FIGURES = ("figure3.png", "pose_difference.png")

    def __init__(self) -> None:
        super().__init__()
        v = QtWidgets.QVBoxLayout(self)
        self.title = QtWidgets.QLabel("No run finished yet.")
        self.title.setWordWrap(True)
        v.addWidget(self.title)
        self.table = QtWidgets.QTableWidget(len(self.ROWS), 3)
        self.table.setHorizontalHeaderLabels(["", "this run", "paper"])
        self.table.verticalHeader().setVisible(False)
        self.table.setEditTriggers(QtWidgets.QAbstractItemView.EditTrigger.NoEditTriggers)
        self.table.horizontalHeader().setSectionResizeMode(0, QtWidgets.QHeaderView.ResizeMode.Stretch)
        self.table.verticalHeader().setDefaultSectionSize(22)
        self.table.setMaximumHeight(24 + 22 * len(self.ROWS) + 4)
        v.addWidget(self.table)
        row = QtWidgets.QHBoxLayout()
        self.images = {name: QtWidgets.QLabel() for name in self.FIGURES}
        for label in self.images.values():
            label.setAlignment(QtCore.Qt.AlignmentFlag.AlignCenter)
            label.setMinimumSize(200, 150)
            row.addWidget(label, 1)
        v.addLayout(row, 1)
        buttons = QtWidgets.QHBoxLayout()
        self.open_report = QtWidgets.QPushButton("Open report")
        self.play = QtWidgets.QPushButton("Play this run")
        self.play.setToolTip("open the Play page with this run's two models")
        for b in (self.open_report, self.play):
            b.setEnabled(False)
            buttons.addWidget(b)
        buttons.addStretch(1)
        v.addLayout(buttons)
        self.summary: dict[str, Any] | None = None

    def show_summary(self, summary: dict[str, Any] | None, plots: dict[str, Path], run: Path | None) -> None:
        self.summary = summary
        ok = summary is not None
        self.open_report.setEnabled(ok)
        self.play.setEnabled(ok)
        if not ok:
            self.title.setText("No run finished yet.")
            return
        wall = summary.get("seconds")
        self.title.setText(f"{run}: preset {summary['settings'].get('preset')}"
                           + (f", {wall:.0f} s" if wall is not None else "")
                           + " (held-out splits; the paper's figures are on real players)")
        for r, (label, model, key, fmt) in enumerate(self.ROWS):
            value = summary["metrics"].get(model, {}).get(key)
            pm, pk = PAPER_KEYS.get(key, (None, None))
            paper = summary["paper"].get(pm, {}).get(pk) if pm else None
            for c, text in enumerate((label, "—" if value is None else fmt.format(value),
                                      "—" if paper is None else fmt.format(paper))):
                self.table.setItem(r, c, QtWidgets.QTableWidgetItem(text))
        for name, label in self.images.items():
            pix = QtGui.QPixmap(str(plots[name])) if name in plots else QtGui.QPixmap()
            label.setPixmap(pix.scaled(480, 320, QtCore.Qt.AspectRatioMode.KeepAspectRatio,
                                       QtCore.Qt.TransformationMode.SmoothTransformation) if not pix.isNull() else pix)
            label.setText("" if not pix.isNull() else f"({name} missing)")


class RunsTable(QtWidgets.QTableWidget):
    """The runs of the runs folder with their main metrics; double-click shows one's results."""

    opened = QtCore.Signal(str)
    COLUMNS = (("run", "name", "{}"), ("preset", "preset", "{}"), ("aug ×", "augment", "{}"),
               ("mid acc", "mid_accuracy", "{:.3f}"), ("events F1", "event_f1", "{:.3f}"),
               ("D mean", "pose_difference_mean", "{:.3f}"), ("contact", "blade_contact_rate", "{:.2f}"),
               ("time (s)", "seconds", "{:.0f}"), ("finished", "finished", "{}"))

    def __init__(self) -> None:
        super().__init__(0, len(self.COLUMNS))
        self.setHorizontalHeaderLabels([c[0] for c in self.COLUMNS])
        self.verticalHeader().setVisible(False)
        self.setEditTriggers(QtWidgets.QAbstractItemView.EditTrigger.NoEditTriggers)
        self.setSelectionBehavior(QtWidgets.QAbstractItemView.SelectionBehavior.SelectRows)
        self.setSortingEnabled(False)
        self.horizontalHeader().setSectionResizeMode(0, QtWidgets.QHeaderView.ResizeMode.Stretch)
        self.runs: list[dict[str, Any]] = []
        self.cellDoubleClicked.connect(lambda row, _col: self.opened.emit(self.runs[row]["run"]))

    def show_runs(self, runs: list[dict[str, Any]]) -> None:
        self.runs = runs
        self.setRowCount(len(runs))
        for r, run in enumerate(runs):
            for c, (_title, key, fmt) in enumerate(self.COLUMNS):
                v = run.get(key)
                text = "—" if v is None else ("yes" if v else "no") if isinstance(v, bool) else fmt.format(v)
                self.setItem(r, c, QtWidgets.QTableWidgetItem(text))

    def selected(self) -> str | None:
        rows = {i.row() for i in self.selectedIndexes()}
        return self.runs[min(rows)]["run"] if rows else None
