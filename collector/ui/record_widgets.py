"""Widgets of the Record page: the prompt arrow, the model's live feedback, the lines of takes."""

from __future__ import annotations

import math

from PySide6 import QtCore, QtGui, QtWidgets

from collector.record_model import ClassScore, RecordStatus
from collector.session import flag_text
from touche.data.schema import CLASS_DIRECTIONS, CLASSES


def class_text(label: int) -> str:
    return CLASSES[int(label)].replace("_", "-") if label else "none"


def take_text(take: dict, fps: float = 90.0) -> str:
    """One line of the takes list: class, duration, flag names, and the model's judgement."""
    asked = f" (asked {class_text(take['prompted'])})" if take["prompted"] != take["label"] else ""
    flags = f"  · {flag_text(take['flags'])}" if take["flags"] else ""
    return f"#{take['index'] + 1}  {class_text(take['label'])}{asked}  {(take['stop'] - take['start']) / fps:.2f} s" \
           f"{flags}{recognition_text(take)}"


def recognition_text(take: dict) -> str:
    """The model's judgement of a take ('' without a recogniser), e.g. '· recognised at 31 %'."""
    if "recognised" not in take:
        return ""
    if take["recognised"]:
        return f"  · recognised at {100 * take['begin_progress']:.0f} %"
    seen = f" (saw {class_text(take['class'])})" if take["class"] else ""
    return f"  · not recognised{seen}"


class PromptWidget(QtWidgets.QWidget):
    """A large arrow in the strike's direction (as the player sees it) and the class name."""

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.label = 0
        self.active = False
        self.caption = ""
        self.setMinimumSize(260, 200)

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
        if self.label in CLASS_DIRECTIONS:
            self._arrow(p, arrow_rect)
        font = p.font()
        font.setPointSizeF(max(12.0, text_h * 0.55))
        font.setBold(True)
        p.setFont(font)
        p.setPen(QtGui.QColor(235, 235, 240))
        p.drawText(QtCore.QRect(r.left(), r.bottom() - text_h - 6, r.width(), text_h),
                   QtCore.Qt.AlignmentFlag.AlignCenter, self.caption)
        p.end()

    def _arrow(self, p: QtGui.QPainter, rect: QtCore.QRect) -> None:
        cx, cy = rect.center().x(), rect.center().y()
        radius = 0.42 * min(rect.width(), rect.height())
        dx, dy = CLASS_DIRECTIONS[self.label]
        color = QtGui.QColor(120, 230, 140) if self.active else QtGui.QColor(150, 150, 160)
        p.setPen(QtGui.QPen(color, max(6.0, radius / 7), QtCore.Qt.PenStyle.SolidLine, QtCore.Qt.PenCapStyle.RoundCap))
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


class ModelFeedback(QtWidgets.QGroupBox):
    """The recogniser while recording: its class and progress now, and per class how many good
    takes it recognised and how early (the take's progress at its begin event)."""

    COLUMNS = ("class", "takes", "recognised", "at")

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__("Model feedback", parent)
        self.setToolTip("The gesture recogniser of the chosen run, on every recorded frame (in the file "
                        "writer's process): its class and progress now, and per class the good takes it "
                        "recognised (a begin event of the right class during the press) and how early")
        v = QtWidgets.QVBoxLayout(self)
        row = QtWidgets.QHBoxLayout()
        self.now = QtWidgets.QLabel("no recogniser chosen")
        self.now.setMinimumWidth(150)
        self.progress = QtWidgets.QProgressBar()
        self.progress.setRange(0, 100)
        self.progress.setFormat("progress %p %")
        self.progress.setToolTip("the recogniser's progress estimate of the gesture it sees now")
        row.addWidget(self.now)
        row.addWidget(self.progress, 1)
        v.addLayout(row)
        self.table = QtWidgets.QTableWidget(len(CLASSES) - 1, len(self.COLUMNS))
        self.table.setHorizontalHeaderLabels(list(self.COLUMNS))
        self.table.verticalHeader().setVisible(False)
        self.table.setEditTriggers(QtWidgets.QAbstractItemView.EditTrigger.NoEditTriggers)
        self.table.setSelectionMode(QtWidgets.QAbstractItemView.SelectionMode.NoSelection)
        header = self.table.horizontalHeader()
        header.setSectionResizeMode(QtWidgets.QHeaderView.ResizeMode.ResizeToContents)
        header.setSectionResizeMode(0, QtWidgets.QHeaderView.ResizeMode.Stretch)
        self.table.verticalHeader().setDefaultSectionSize(20)
        self.table.setMinimumHeight(8 * 20 + 28)
        self.table.setToolTip("per class: good takes judged, how many the recogniser recognised, and the "
                              "mean progress of the take at its begin event (lower is earlier)")
        v.addWidget(self.table)
        self.set_scores([ClassScore(c) for c in range(1, len(CLASSES))])

    def set_enabled_run(self, run: str | None) -> None:
        self.now.setText("model: waiting for frames" if run else "no recogniser chosen")
        self.progress.setValue(0)

    def show_now(self, st: RecordStatus) -> None:
        self.now.setText(f"model: {class_text(st.model_label)} ({100 * st.model_confidence:.0f} %)")
        self.progress.setValue(int(round(100 * st.model_progress)) if st.model_label else 0)

    def set_scores(self, scores: list[ClassScore]) -> None:
        for r, sc in enumerate(scores):
            at = f"{100 * sc.begin_progress:.0f} %" if sc.recognised else "-"
            rate = f"{sc.recognised} ({100 * sc.rate:.0f} %)" if sc.takes else "-"
            for c, text in enumerate((class_text(sc.label), str(sc.takes), rate, at)):
                item = QtWidgets.QTableWidgetItem(text)
                if c == 2 and sc.takes and sc.rate < 0.5:
                    item.setForeground(QtGui.QColor(240, 120, 100))  # a weak class
                self.table.setItem(r, c, item)
