"""Building the shell in tests: a window that answers its own questions when the test ends."""

from __future__ import annotations

from PySide6 import QtWidgets

Button = QtWidgets.QMessageBox.StandardButton


def discard_all(window) -> None:
    """At a test's end: unsaved edits are discarded and busy pages stopped, without a dialog."""
    window.ask = lambda _title, _text, buttons, _default: Button.Discard if buttons & Button.Discard else Button.Yes


def studio_window(qtbot, *args, size=(1200, 800), active: bool = True, **kwargs):
    from studio.app import StudioWindow

    win = StudioWindow(*args, **kwargs)
    qtbot.addWidget(win, before_close_func=discard_all)
    win.resize(*size)
    win.show()
    qtbot.waitExposed(win)
    if active:
        win.activateWindow()
        qtbot.waitUntil(win.isActiveWindow, timeout=5000)
    return win


def answer_next_question(qtbot, button: Button, seen: list | None = None, timeout_ms: int = 5000) -> None:
    """Click ``button`` in the next modal question box, once it shows (call before the action)."""
    from PySide6 import QtCore

    def click() -> None:
        box = QtWidgets.QApplication.activeModalWidget()
        if isinstance(box, QtWidgets.QMessageBox):
            if seen is not None:
                seen.append(box.text())
            box.button(button).click()
        else:
            QtCore.QTimer.singleShot(20, click)

    QtCore.QTimer.singleShot(0, click)
