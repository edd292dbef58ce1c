"""Errors the user sees: one-line dialogs, and unexpected exceptions logged and shown.

Every error meant for the user is a ``ToucheError`` whose message is the line the command
line would print; the shell shows it in a dialog and goes on. An exception nobody expected
(a bug) is written whole to the log file and shown as one line that says where the log is;
the application stays up.
"""

from __future__ import annotations

import logging
import os
import sys
import traceback
from pathlib import Path

from PySide6 import QtCore, QtWidgets

log = logging.getLogger("touche.studio")


def log_path() -> Path:
    base = Path(os.environ.get("XDG_STATE_HOME") or Path.home() / ".local" / "state")
    return base / "touche-studio" / "studio.log"


def log_to_file() -> None:
    """Send the studio's log to :func:`log_path` (once per process; the file stays open)."""
    path = log_path()
    if any(isinstance(h, logging.FileHandler) and h.baseFilename == str(path) for h in log.handlers):
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        handler = logging.FileHandler(path, encoding="utf-8")
    except OSError:
        return
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    log.addHandler(handler)
    log.setLevel(logging.INFO)


def show_error(parent: QtWidgets.QWidget | None, message: str, title: str = "Touché Studio") -> QtWidgets.QMessageBox:
    """A one-line error in a dialog that does not block the caller (it stays until dismissed)."""
    box = QtWidgets.QMessageBox(QtWidgets.QMessageBox.Icon.Critical, title, str(message),
                                QtWidgets.QMessageBox.StandardButton.Ok, parent)
    box.setObjectName("errorDialog")
    box.setAttribute(QtCore.Qt.WidgetAttribute.WA_DeleteOnClose)
    box.open()
    return box


def unexpected_message(exc: BaseException) -> str:
    return f"unexpected error: {type(exc).__name__}: {exc} (the details are in {log_path()})"


class ExceptionHook:
    """``sys.excepthook`` for the application: log the trace, show one line, keep running."""

    def __init__(self, window: QtWidgets.QWidget) -> None:
        self.window = window
        self.previous = sys.excepthook
        self.shown: list[str] = []
        log_to_file()

    def __call__(self, exc_type, exc, tb) -> None:
        if issubclass(exc_type, KeyboardInterrupt):
            self.previous(exc_type, exc, tb)
            return
        log.error("uncaught exception:\n%s", "".join(traceback.format_exception(exc_type, exc, tb)))
        message = unexpected_message(exc)
        self.shown.append(message)
        print(message, file=sys.stderr)
        show_error(self.window, message)

    def install(self) -> ExceptionHook:
        sys.excepthook = self
        return self

    def uninstall(self) -> None:
        if sys.excepthook is self:
            sys.excepthook = self.previous
