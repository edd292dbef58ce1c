"""The Touché Studio main window: the Record, Import and Label pages in one shell.

Each page is a view over its own Qt-free model (``RecordModel``, ``ImportSession``, the
labeler's edit model), built here and passed in; the shell owns no data of its own.
"""

from __future__ import annotations

import os

from PySide6 import QtGui, QtWidgets

from collector.mocap.import_session import ImportSession
from collector.record_model import RecordModel
from collector.ui.import_page import ImportPage
from collector.ui.record_page import RecordPage
from labeler.ui.window import LabelerWindow

PAGES = ("Record", "Import", "Label")


class StudioWindow(QtWidgets.QMainWindow):
    def __init__(self, path: str | os.PathLike | None = None, *, with_3d: bool = True, page: str | None = None) -> None:
        super().__init__()
        self.setWindowTitle("Touché Studio")
        self.tabs = QtWidgets.QTabWidget()
        self.setCentralWidget(self.tabs)
        self.record_model = RecordModel()
        self.record_page = RecordPage(self.record_model, scene=with_3d)
        self.import_session = ImportSession()
        self.import_page = ImportPage(self.import_session, with_3d=with_3d)
        # the Labeler is a main window of its own; hosted here as a plain widget
        self.labeler = LabelerWindow(None, with_3d=with_3d)
        self.labeler.setWindowFlags(QtGui.Qt.WindowType.Widget)
        self.tabs.addTab(self.record_page, "Record")
        self.tabs.addTab(self.import_page, "Import")
        self.tabs.addTab(self.labeler, "Label")
        self._menus()
        if path:
            self.open_dataset(path)
        if page:
            self.show_page(page)
        self.resize(1400, 900)
        self.statusBar().showMessage("Ready")

    def _menus(self) -> None:
        file_menu = self.menuBar().addMenu("&File")
        open_act = file_menu.addAction("&Open dataset…")
        open_act.setShortcut(QtGui.QKeySequence.StandardKey.Open)
        open_act.triggered.connect(self._ask_open)
        file_menu.addSeparator()
        quit_act = file_menu.addAction("&Quit")
        quit_act.setShortcut(QtGui.QKeySequence.StandardKey.Quit)
        quit_act.triggered.connect(self.close)
        view_menu = self.menuBar().addMenu("&Pages")
        for i, name in enumerate(PAGES):
            act = view_menu.addAction(name)
            act.setShortcut(QtGui.QKeySequence(f"Ctrl+{i + 1}"))
            act.triggered.connect(lambda _=False, n=name: self.show_page(n))

    def show_page(self, name: str) -> None:
        if name not in PAGES:
            raise ValueError(f"no page {name!r}; pages are {', '.join(PAGES)}")
        self.tabs.setCurrentIndex(PAGES.index(name))

    def _ask_open(self) -> None:
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, "Open dataset", "", "Touché datasets (*.h5)")
        if path:
            self.open_dataset(path)

    def open_dataset(self, path: str | os.PathLike) -> None:
        self.labeler.open_file(path)
        self.show_page("Label")
        self.statusBar().showMessage(f"Opened {path}")

    def closeEvent(self, event: QtGui.QCloseEvent) -> None:
        for page in (self.record_page, self.labeler):
            if not page.close():
                event.ignore()
                return
        super().closeEvent(event)
