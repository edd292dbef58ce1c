"""``Page``: what the application shell expects of each of its pages.

A page is a view over a Qt-free model that the shell builds and passes in. The shell owns the
one menu bar and status bar and the window title; a page tells it what changed through
signals and answers its questions through the methods below (each with a harmless default, so
that a page implements only what it has: a document, undo, a running job, menus of its own).
"""

from __future__ import annotations

import os

from PySide6 import QtCore, QtGui, QtWidgets


class Page(QtWidgets.QWidget):
    """Base class of the shell's pages (see the module doc)."""

    #: the document, its modified state or the undo/redo availability changed
    stateChanged = QtCore.Signal()
    #: a transient message for the status bar (text, milliseconds; 0 = until the next one)
    statusMessage = QtCore.Signal(str, int)
    #: a user-facing error, one line as the command line would print it: the shell shows a dialog
    errorRaised = QtCore.Signal(str)
    #: ask the shell to open a file on another page (page name, path), e.g. "Open in Label"
    openRequested = QtCore.Signal(str, str)

    # --- the document ----------------------------------------------------------------------
    def document(self) -> str | None:
        """The path of the open file, for the window title; None when there is none."""
        return None

    def is_modified(self) -> bool:
        """Unsaved changes the user would lose."""
        return False

    def open_file(self, path: str | os.PathLike) -> None:
        """Open ``path``; raise a ``ToucheError`` with one line when it cannot be opened."""
        raise NotImplementedError(f"{type(self).__name__} opens no files")

    def save(self) -> bool:
        """Save the document; False when it could not be saved (the page reported why)."""
        return True

    def save_as(self, path: str | os.PathLike) -> bool:
        return False

    def save_as_filter(self) -> str:
        """The file dialog's filter for Save As; empty when the page has nothing to save."""
        return ""

    # --- undo ------------------------------------------------------------------------------
    def can_undo(self) -> bool:
        return False

    def can_redo(self) -> bool:
        return False

    def undo(self) -> None:
        pass

    def redo(self) -> None:
        pass

    # --- work that must not be cut short -----------------------------------------------------
    def busy_reason(self) -> str:
        """What is running that quitting would stop (e.g. "a recording is running"), or ''."""
        return ""

    def stop_work(self) -> None:
        """Stop what :meth:`busy_reason` names, keeping everything it produced."""

    # --- the shell's menus and lifetime ------------------------------------------------------
    def page_menus(self) -> list[QtWidgets.QMenu]:
        """Menus of this page, shown in the menu bar while it is the current page."""
        return []

    def activated(self) -> None:
        """The page became the current one."""

    def shutdown(self) -> None:
        """The window closes: stop timers, release models (after any questions; may be called twice)."""

    def closeEvent(self, event: QtGui.QCloseEvent) -> None:
        """A page shown alone (tests, tools) shuts down when closed; in the shell the shell asks first."""
        self.shutdown()
        super().closeEvent(event)

    # --- helpers for pages -----------------------------------------------------------------
    def add_action(self, menu: QtWidgets.QMenu | None, text: str, keys, slot, tip: str = "") -> QtGui.QAction:
        """An action of this page. Its shortcut works anywhere in the window, but only while the
        page is shown (Qt ignores shortcuts of hidden widgets), so two pages may use one key."""
        a = QtGui.QAction(text, self)
        if keys:
            a.setShortcuts([QtGui.QKeySequence(k) for k in (keys if isinstance(keys, (list, tuple)) else [keys])])
        a.setShortcutContext(QtCore.Qt.ShortcutContext.WindowShortcut)
        if tip:
            a.setToolTip(tip)
            a.setStatusTip(tip)
        a.triggered.connect(slot)
        self.addAction(a)
        if menu is not None:
            menu.addAction(a)
        return a
