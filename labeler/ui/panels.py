"""Side panels of the Labeler: the stream/clip browser, the QA list and the shortcut overlay."""

from __future__ import annotations

from PySide6 import QtCore, QtGui, QtWidgets

from labeler.browser import ANY, BrowserModel
from labeler.qa import REASONS

# (keys, what) in the style of ELAN and Label Studio; the window binds the same keys
SHORTCUTS: tuple[tuple[str, str], ...] = (
    ("Space", "play / pause"),
    ("Left / Right", "previous / next frame"),
    ("Shift+Left / Shift+Right", "one second back / forward"),
    ("Home / End", "start / end of the stream"),
    ("Alt+Left / Alt+Right, Tab", "previous / next segment (selects it)"),
    ("Ctrl+click / Shift+click", "add a segment to the selection / select a range"),
    ("Ctrl+A, Esc", "select every segment in view / clear the selection"),
    ("[ / ]", "slower / faster playback"),
    ("L", "loop the selected segment (or the stream)"),
    ("Ctrl+Wheel, + / -", "zoom in / out around the pointer or the playhead"),
    ("Wheel, PgUp / PgDn, drag a plot", "scroll / pan the timeline"),
    ("0", "show the whole stream"),
    ("1 .. 8", "set the class of the selected segments (and the class new segments get)"),
    ("drag a boundary", "move a segment's start or stop"),
    ("drag on empty track", "add a segment of the current class"),
    ("drag on the progress curve", "hand-edit progress (kept monotonic 0 to 1)"),
    ("S", "split the selected segment at the playhead"),
    ("M", "merge the selected segment with the next one"),
    ("Delete / Backspace", "delete the selected segments"),
    ("B", "mark the selected segments bad (again: unmark)"),
    ("right-click", "class, prompted class, flags of the selected segments; split, merge"),
    ("Shift+B", "mark the stream bad (again: unmark)"),
    ("R", "re-derive the selected segment's progress from its boundaries"),
    ("T", "trim the stream to the visible range"),
    ("Q / Shift+Q", "next / previous QA finding"),
    ("Ctrl+Z / Ctrl+Shift+Z, Ctrl+Y", "undo / redo"),
    ("Ctrl+S / Ctrl+Shift+S", "save (atomic; the audit log goes into the file) / save as"),
    ("Ctrl+O", "open a file (unsaved edits are asked about first)"),
    ("F1 or ?", "this help"),
)


class BrowserView(QtWidgets.QWidget):
    """Filters and the table of streams (or clips) of a ``BrowserModel``."""

    streamActivated = QtCore.Signal(str)

    COLUMNS = ("name", "subject", "duration", "classes", "flags")

    def __init__(self, model: BrowserModel, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.model = model
        layout = QtWidgets.QVBoxLayout(self)
        form = QtWidgets.QFormLayout()
        self.subject = QtWidgets.QComboBox()
        self.cls = QtWidgets.QComboBox()
        self.flag = QtWidgets.QComboBox()
        tips = {"subject": "show the streams of one subject", "class": "show the streams that hold this class",
                "flag": "show the streams with this flag (bad, a segment flag, still_missing, or unflagged)"}
        for label, combo in (("subject", self.subject), ("class", self.cls), ("flag", self.flag)):
            combo.setToolTip(tips[label])
            form.addRow(label, combo)
        layout.addLayout(form)
        self.table = QtWidgets.QTableWidget(0, len(self.COLUMNS))
        self.table.setHorizontalHeaderLabels(list(self.COLUMNS))
        self.table.setSelectionBehavior(QtWidgets.QAbstractItemView.SelectionBehavior.SelectRows)
        self.table.setEditTriggers(QtWidgets.QAbstractItemView.EditTrigger.NoEditTriggers)
        self.table.verticalHeader().setVisible(False)
        self.table.horizontalHeader().setStretchLastSection(True)
        self.table.setToolTip("the streams (or clips) of the file; click one to open it (the open one is bold)")
        layout.addWidget(self.table)
        self.current: str | None = None
        self._fill_filters()
        self.subject.currentTextChanged.connect(lambda t: model.set_filter(subject=t if t != "any" else ANY))
        self.cls.currentTextChanged.connect(lambda t: model.set_filter(cls=t if t != "any" else ANY))
        self.flag.currentTextChanged.connect(lambda t: model.set_filter(flag=t if t != "any" else ANY))
        self.table.cellClicked.connect(self._activated)
        model.subscribe(self.refresh)
        self.refresh()

    def _fill_filters(self) -> None:
        for combo, values in ((self.subject, self.model.subjects()), (self.cls, self.model.classes()),
                              (self.flag, self.model.flags())):
            combo.blockSignals(True)
            current = combo.currentText()
            combo.clear()
            combo.addItems(["any", *values])
            if current in values:
                combo.setCurrentText(current)
            combo.blockSignals(False)

    def refresh(self) -> None:
        rows = self.model.rows()
        self.table.setRowCount(len(rows))
        for i, r in enumerate(rows):
            m, s = divmod(r.seconds, 60)
            cells = (r.name, r.subject or "-", f"{int(m)}:{s:04.1f}", r.kind or r.classes_text, ", ".join(r.flags))
            for j, text in enumerate(cells):
                item = QtWidgets.QTableWidgetItem(text)
                if j == 3:
                    item.setToolTip(r.classes_text)
                self.table.setItem(i, j, item)
        self.table.resizeColumnsToContents()
        self.set_current(self.current)

    def set_current(self, name: str | None) -> None:
        """Highlight the open stream: its row selected and bold."""
        self.current = name
        self.table.clearSelection()
        for i in range(self.table.rowCount()):
            is_open = self.table.item(i, 0).text() == name
            for j in range(self.table.columnCount()):
                item = self.table.item(i, j)
                font = item.font()
                font.setBold(is_open)
                item.setFont(font)
            if is_open:
                self.table.selectRow(i)

    def names(self) -> list[str]:
        return [self.table.item(i, 0).text() for i in range(self.table.rowCount())]

    def _activated(self, row: int, _col: int) -> None:
        self.streamActivated.emit(self.table.item(row, 0).text())


class QAPanel(QtWidgets.QWidget):
    """The suspicious spans of a QA report; activating one jumps to it."""

    jump = QtCore.Signal(str, int, int)  # stream, start, stop
    runRequested = QtCore.Signal()

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        layout = QtWidgets.QVBoxLayout(self)
        self.button = QtWidgets.QPushButton("Run QA")
        self.button.setToolTip("quality checks of the file with the unsaved edits: what touche qa reports")
        self.button.clicked.connect(self.runRequested.emit)
        layout.addWidget(self.button)
        self.summary = QtWidgets.QLabel("")
        self.summary.setWordWrap(True)
        layout.addWidget(self.summary)
        self.list = QtWidgets.QTreeWidget()
        self.list.setHeaderLabels(["stream", "time", "label", "reasons"])
        self.list.setRootIsDecorated(False)
        self.list.setToolTip("suspicious spans; click one (or press Q / Shift+Q) to jump to it")
        self.list.itemActivated.connect(self._activate)
        self.list.itemClicked.connect(self._activate)
        layout.addWidget(self.list, 2)
        self.details = QtWidgets.QLabel("")
        self.details.setWordWrap(True)
        self.details.setTextFormat(QtCore.Qt.TextFormat.RichText)
        self.details.setAlignment(QtCore.Qt.AlignmentFlag.AlignTop | QtCore.Qt.AlignmentFlag.AlignLeft)
        self.details.setToolTip("the selected finding in full: every reason with what it means, and the measures")
        scroll = QtWidgets.QScrollArea()
        scroll.setWidgetResizable(True)
        scroll.setWidget(self.details)
        scroll.setFrameShape(QtWidgets.QFrame.Shape.NoFrame)
        layout.addWidget(scroll, 1)
        self.entries: list[dict] = []
        self.current = -1

    def set_report(self, report: dict | None) -> None:
        """Show a QA report; None clears the panel (a new file)."""
        report = report or {}
        self.entries = list(report.get("suspicious", []))
        s = report.get("summary", {})
        by = ", ".join(f"{k} {v}" for k, v in s.get("by_reason", {}).items()) or "no problems found"
        self.summary.setText(f"{s.get('suspicious', 0)} suspicious: {by}" if report else "not run yet")
        self.list.clear()
        for e in self.entries:
            t0, t1 = e.get("seconds", [0, 0])
            item = QtWidgets.QTreeWidgetItem([e["stream"], f"{t0:.2f}-{t1:.2f} s", e["label"], ", ".join(e["reasons"])])
            item.setToolTip(3, "\n".join(f"{r}: {REASONS.get(r, '')}" for r in e["reasons"]))
            self.list.addTopLevelItem(item)
        for col in range(3):
            self.list.resizeColumnToContents(col)
        self.current = -1
        self.details.setText("")

    @staticmethod
    def finding_html(e: dict) -> str:
        """One finding in full: where, every reason with its meaning, and the details measured."""
        t0, t1 = e.get("seconds", [0, 0])
        lines = [f"<b>{e['stream']}</b> {t0:.2f}-{t1:.2f} s (frames {e['start']}-{e['stop']}), {e['label']}"]
        lines += [f"<b>{r}</b>: {REASONS.get(r, '')}" for r in e["reasons"]]
        details = e.get("details") or {}
        if details:
            lines.append(", ".join(f"{k} {v}" for k, v in details.items()))
        return "<br>".join(lines)

    def step(self, direction: int = 1) -> None:
        if not self.entries:
            return
        self.current = (self.current + direction) % len(self.entries)
        self.list.setCurrentItem(self.list.topLevelItem(self.current))
        self._show(self.entries[self.current])

    def _activate(self, item: QtWidgets.QTreeWidgetItem, _col: int = 0) -> None:
        self.current = self.list.indexOfTopLevelItem(item)
        self._show(self.entries[self.current])

    def _show(self, e: dict) -> None:
        self.details.setText(self.finding_html(e))
        self.jump.emit(e["stream"], int(e["start"]), int(e["stop"]))


class HelpOverlay(QtWidgets.QFrame):
    """The keyboard shortcuts over the window, half transparent; any key or click closes it."""

    def __init__(self, parent: QtWidgets.QWidget) -> None:
        super().__init__(parent)
        self.setStyleSheet("HelpOverlay { background: rgba(10, 12, 16, 225); border-radius: 8px; }"
                           "QLabel { color: #e8e8ee; }")
        layout = QtWidgets.QGridLayout(self)
        title = QtWidgets.QLabel("<b>Keyboard and mouse</b> (ELAN / Label Studio style)")
        layout.addWidget(title, 0, 0, 1, 2)
        for i, (keys, what) in enumerate(SHORTCUTS, start=1):
            k = QtWidgets.QLabel(f"<b>{keys}</b>")
            layout.addWidget(k, i, 0)
            layout.addWidget(QtWidgets.QLabel(what), i, 1)
        self.hide()

    def toggle(self) -> None:
        if self.isVisible():
            self.hide()
            return
        p = self.parentWidget()
        self.adjustSize()
        self.move(max(0, (p.width() - self.width()) // 2), max(0, (p.height() - self.height()) // 2))
        self.raise_()
        self.show()

    def mousePressEvent(self, ev: QtGui.QMouseEvent) -> None:
        self.hide()
