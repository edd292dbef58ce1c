"""The one way the project's programs create their ``QApplication``."""

from __future__ import annotations

import sys

from PySide6 import QtWidgets

from touche.ui.scene import share_gl_contexts


def application(argv: list[str] | None = None) -> QtWidgets.QApplication:
    """The running QApplication, or a new one set up so that every GL view shares resources."""
    app = QtWidgets.QApplication.instance()
    if app is None:
        share_gl_contexts()
        app = QtWidgets.QApplication(sys.argv[:1] if argv is None else argv)
    return app
