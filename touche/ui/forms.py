"""Small helpers for the pages' forms: a widget with its tooltip, a field with a chooser button."""

from __future__ import annotations

from PySide6 import QtWidgets


def tip(widget: QtWidgets.QWidget, text: str) -> QtWidgets.QWidget:
    """``widget`` with ``text`` as its tooltip (so a form builds a widget in one expression)."""
    widget.setToolTip(text)
    return widget


def with_chooser(field: QtWidgets.QLineEdit, text: str, choose) -> QtWidgets.QHBoxLayout:
    """A text field with a "…" button beside it (tooltip ``text``) that calls ``choose``."""
    button = tip(QtWidgets.QToolButton(), text)
    button.setText("…")
    button.clicked.connect(choose)
    row = QtWidgets.QHBoxLayout()
    row.setContentsMargins(0, 0, 0, 0)
    row.addWidget(field, 1)
    row.addWidget(button)
    return row
