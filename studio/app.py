"""The Touché Studio main window: one shell, one menu bar, the registered pages.

Each page (``studio.pages``) is a view over a Qt-free model built by its builder and handed to
the page; the shell owns no data of its own. It owns the window: the menu bar (File, Edit,
the current page's own menus, Pages, Help), the status bar, the title (the file and a ``*``
for unsaved changes), the recent files, and the questions that keep work safe: opening another
file, closing or quitting with unsaved edits asks Save / Discard / Cancel, and quitting while a
page is busy (a recording) asks before anything is stopped. Cancel leaves everything as it was.
"""

from __future__ import annotations

import os
from pathlib import Path

from PySide6 import QtCore, QtGui, QtWidgets

from studio import pages as registry
from studio.errors import show_error
from touche import ToucheError
from touche.ui.page import Page

RECENT_KEY = "recent_files"
MAX_RECENT = 10
Button = QtWidgets.QMessageBox.StandardButton


def settings() -> QtCore.QSettings:
    return QtCore.QSettings(QtCore.QSettings.Format.IniFormat, QtCore.QSettings.Scope.UserScope, "touche", "studio")


def open_filter() -> str:
    suffixes = " ".join(f"*{s}" for s in registry.MOCAP_SUFFIXES)
    return f"Touché datasets (*.h5);;Motion capture ({suffixes});;All files (*)"


def dataset_kind(path: str | os.PathLike) -> str:
    """The kind of a dataset file ("gestures", "mocap", "fight"); a bad file raises its one-line
    error (a fight file's, when its page opens it)."""
    from touche.data import Dataset
    from touche.data.fight import KIND, is_fight

    if is_fight(path):
        return KIND

    with Dataset.open(path) as ds:
        return ds.kind


class StudioWindow(QtWidgets.QMainWindow):
    def __init__(self, path: str | os.PathLike | None = None, *, with_3d: bool = True, page: str | None = None,
                 pages: tuple[str, ...] | None = None, settings_store: QtCore.QSettings | None = None) -> None:
        super().__init__()
        self.settings = settings_store or settings()
        self.specs = [registry.spec(n) for n in pages] if pages else list(registry.pages())
        self.pages: dict[str, Page] = {}
        self.tabs = QtWidgets.QTabWidget()
        self.tabs.setDocumentMode(True)
        self.tabs.setTabBarAutoHide(True)  # one page alone (touche label) shows no tab bar
        self.setCentralWidget(self.tabs)
        context = registry.PageContext(with_3d=with_3d)
        for spec in self.specs:
            view = spec.build(context)
            view.setObjectName(f"{spec.name}Page")
            self.pages[spec.name] = view
            self.tabs.addTab(view, spec.name)
            view.stateChanged.connect(self._refresh)
            view.statusMessage.connect(lambda text, ms: self.statusBar().showMessage(text, ms))
            view.errorRaised.connect(self.show_error)
            view.openRequested.connect(self._open_on)
        self._page_menus: list[QtGui.QAction] = []
        self._build_menus()
        self.tabs.currentChanged.connect(self._page_changed)
        self._closed = False
        self._fit_to_screen()
        self.statusBar().showMessage("Ready")
        self._page_changed()
        if path:
            self.open_path(path)
        if page:
            self.show_page(page)

    # --- menus -------------------------------------------------------------------------------
    def _action(self, menu: QtWidgets.QMenu, text: str, keys, slot, tip: str = "") -> QtGui.QAction:
        a = menu.addAction(text)
        if keys:
            a.setShortcuts([QtGui.QKeySequence(k) for k in (keys if isinstance(keys, (list, tuple)) else [keys])])
        a.setStatusTip(tip)
        a.triggered.connect(slot)
        return a

    def _build_menus(self) -> None:
        mb = self.menuBar()
        f = self.file_menu = mb.addMenu("&File")
        self._action(f, "&Open…", "Ctrl+O", self.ask_open, "open a dataset or mocap files")
        self.recent_menu = f.addMenu("Open &Recent")
        self.recent_menu.aboutToShow.connect(self._fill_recent)
        f.addSeparator()
        self.save_action = self._action(f, "&Save", "Ctrl+S", self.save)
        self.save_as_action = self._action(f, "Save &As…", "Ctrl+Shift+S", self.save_as)
        f.addSeparator()
        self._action(f, "&Quit", "Ctrl+Q", self.close)
        e = self.edit_menu = mb.addMenu("&Edit")
        self.undo_action = self._action(e, "&Undo", "Ctrl+Z", lambda: self.current_page().undo())
        self.redo_action = self._action(e, "&Redo", ["Ctrl+Shift+Z", "Ctrl+Y"], lambda: self.current_page().redo())
        self._pages_anchor = mb.addSeparator()  # the current page's menus go before Pages
        p = self.pages_menu = mb.addMenu("&Pages")
        for spec in self.specs:
            self._action(p, spec.name, spec.shortcut, lambda _=False, n=spec.name: self.show_page(n), spec.tip)
        h = mb.addMenu("&Help")
        self._action(h, "&Keyboard shortcuts", None, self.show_shortcuts)
        self._action(h, "&About Touché Studio", None, self.show_about)

    def _fill_recent(self) -> None:
        self.recent_menu.clear()
        recent = self.recent_files()
        for path in recent:
            self.recent_menu.addAction(path, lambda p=path: self.open_path(p))
        if not recent:
            self.recent_menu.addAction("(none)").setEnabled(False)

    def recent_files(self) -> list[str]:
        value = self.settings.value(RECENT_KEY, [])
        return [str(v) for v in ([value] if isinstance(value, str) else value or [])]

    def _remember(self, path: Path) -> None:
        p = str(path.resolve())
        self.settings.setValue(RECENT_KEY, [p] + [r for r in self.recent_files() if r != p][: MAX_RECENT - 1])

    # --- pages -------------------------------------------------------------------------------
    def current_page(self) -> Page:
        return self.tabs.currentWidget()

    def current_name(self) -> str:
        return self.tabs.tabText(self.tabs.currentIndex())

    def show_page(self, name: str) -> Page:
        spec = registry.spec(name)
        if spec.name not in self.pages:
            raise ValueError(f"no page {name!r} in this window; pages are {', '.join(self.pages)}")
        page = self.pages[spec.name]
        self.tabs.setCurrentWidget(page)
        return page

    def _page_changed(self, _index: int = -1) -> None:
        mb = self.menuBar()
        for a in self._page_menus:
            mb.removeAction(a)
        page = self.current_page()
        self._page_menus = [menu.menuAction() for menu in page.page_menus()] if page else []
        for a in self._page_menus:
            mb.insertAction(self._pages_anchor, a)
        if page is not None:
            page.activated()
        self._refresh()

    def _refresh(self) -> None:
        page = self.current_page()
        if page is None:
            return
        doc = page.document()
        name = self.current_name()
        title = f"{Path(doc).name}{'*' if page.is_modified() else ''} — {name} — Touché Studio" if doc \
            else f"{name} — Touché Studio"
        self.setWindowTitle(title)
        self.undo_action.setEnabled(page.can_undo())
        self.redo_action.setEnabled(page.can_redo())
        self.save_action.setEnabled(bool(doc) or bool(page.save_as_filter()))
        self.save_as_action.setEnabled(bool(page.save_as_filter()))

    # --- opening -----------------------------------------------------------------------------
    def ask_open(self) -> None:
        paths, _ = QtWidgets.QFileDialog.getOpenFileNames(self, "Open", "", open_filter())
        for path in paths:
            self.open_path(path)

    def page_for(self, path: Path) -> str:
        """The page that opens ``path`` (a folder: a run folder); a dataset that cannot be read
        raises its one-line error."""
        if path.is_dir():
            key = registry.RUN_FOLDER
        else:
            key = path.suffix.lower() if path.suffix.lower() in registry.MOCAP_SUFFIXES else dataset_kind(path)
        for spec in self.specs:
            if key in spec.opens:
                return spec.name
        raise ToucheError(f"{path}: no page of this window opens {key} files")

    def open_path(self, path: str | os.PathLike) -> bool:
        """Open ``path`` on the page for its kind, asking first about that page's unsaved edits.

        Errors (a file that is not HDF5, truncated, of another kind) are shown as one-line
        dialogs; returns whether the file was opened.
        """
        path = Path(path)
        try:
            if not path.is_file() and not path.is_dir():
                raise ToucheError(f"{path}: no such file")
            name = self.page_for(path)
        except ToucheError as e:
            self.show_error(str(e))
            return False
        return self._open_on(name, str(path))

    def _open_on(self, name: str, path: str) -> bool:
        if name not in self.pages:
            self.show_error(f"{path}: this window has no {name} page (pages: {', '.join(self.pages)})")
            return False
        page = self.pages[name]
        if not self.may_discard(page):
            return False
        try:
            page.open_file(path)
        except ToucheError as e:
            self.show_error(str(e))
            return False
        self._remember(Path(path))
        self.show_page(name)
        self.statusBar().showMessage(f"Opened {path}", 5000)
        self._refresh()
        return True

    # --- saving ------------------------------------------------------------------------------
    def save(self) -> bool:
        page = self.current_page()
        if page.document() is None and page.save_as_filter():
            return self.save_as()
        ok = page.save()
        self._refresh()
        return ok

    def save_as(self) -> bool:
        page = self.current_page()
        filt = page.save_as_filter()
        if not filt:
            return False
        start = page.document() or ""
        path, _ = QtWidgets.QFileDialog.getSaveFileName(self, "Save As", start, filt)
        if not path:
            return False
        ok = page.save_as(path)
        if ok:
            self._remember(Path(path))
        self._refresh()
        return ok

    # --- the questions -----------------------------------------------------------------------
    def ask(self, title: str, text: str, buttons, default) -> Button:
        """A modal question (the one place the shell asks; tests answer it through the dialog)."""
        box = QtWidgets.QMessageBox(QtWidgets.QMessageBox.Icon.Question, title, text, buttons, self)
        box.setObjectName("question")
        box.setDefaultButton(default)
        return Button(box.exec())

    def may_discard(self, page: Page) -> bool:
        """Before a page's document goes away: Save, Discard or Cancel its unsaved changes."""
        if not page.is_modified():
            return True
        doc = Path(page.document()).name if page.document() else "this page"
        answer = self.ask("Unsaved changes", f"Save the changes to {doc} first?",
                          Button.Save | Button.Discard | Button.Cancel, Button.Save)
        if answer == Button.Save:
            return self.save_page(page)
        return answer == Button.Discard

    def save_page(self, page: Page) -> bool:
        current = self.current_page()
        if page is not current:
            self.tabs.setCurrentWidget(page)
        ok = self.save()
        if page is not current and ok:
            self.tabs.setCurrentWidget(current)
        return ok

    def closeEvent(self, event: QtGui.QCloseEvent) -> None:
        # every question first; only once all are answered is anything stopped or dropped
        for name, page in self.pages.items():
            reason = page.busy_reason()
            if reason:
                self.show_page(name)
                answer = self.ask("Quit while busy", f"{reason}. Stop it and quit?", Button.Yes | Button.Cancel,
                                  Button.Cancel)
                if answer != Button.Yes:
                    event.ignore()
                    return
        for page in self.pages.values():
            if not self.may_discard(page):
                event.ignore()
                return
        self.shutdown()
        super().closeEvent(event)

    def shutdown(self) -> None:
        if self._closed:
            return
        self._closed = True
        for page in self.pages.values():
            if page.busy_reason():
                page.stop_work()
            page.shutdown()

    # --- errors and help ---------------------------------------------------------------------
    def show_error(self, message: str) -> QtWidgets.QMessageBox:
        self.statusBar().showMessage(message, 10000)
        return show_error(self, message)

    def show_shortcuts(self) -> None:
        rows = []
        for widget, label in ((self, "Studio"), (self.current_page(), self.current_name())):
            for a in widget.findChildren(QtGui.QAction):
                keys = ", ".join(k.toString(QtGui.QKeySequence.SequenceFormat.NativeText) for k in a.shortcuts())
                if keys and a.text():
                    rows.append(f"{label}: {a.text().replace('&', '')}\t{keys}")
        QtWidgets.QMessageBox.information(self, "Keyboard shortcuts", "\n".join(sorted(set(rows))))

    def show_about(self) -> None:
        from touche import __version__

        QtWidgets.QMessageBox.about(self, "Touché Studio", f"Touché Studio {__version__}\nData-driven VR sword "
                                    "fighting (Dehesa et al., CHI 2020): record, import, label, train, play.")

    # --- size --------------------------------------------------------------------------------
    def _fit_to_screen(self) -> None:
        screen = self.screen() or QtGui.QGuiApplication.primaryScreen()
        avail = screen.availableGeometry() if screen is not None else QtCore.QRect(0, 0, 1600, 1000)
        self.resize(min(1400, int(avail.width() * 0.95)), min(900, int(avail.height() * 0.92)))

    def screenshot(self) -> QtGui.QImage:
        """The window as an image, with the current page's 3D view rendered into it."""
        img = self.grab().toImage()
        scene = getattr(self.current_page(), "scene", None)
        if scene is not None and scene.isVisible():
            gl_img = scene.grab_image()
            pos = scene.mapTo(self, QtCore.QPoint(0, 0))
            p = QtGui.QPainter(img)
            p.drawImage(QtCore.QRect(pos, scene.size()), gl_img)
            for child in scene.findChildren(QtWidgets.QWidget, options=QtCore.Qt.FindChildOption.FindDirectChildrenOnly):
                if child is not scene.view and child.isVisible():  # the overlays: legend, Layers button
                    p.drawPixmap(pos + child.pos(), child.grab())
            p.end()
        return img
