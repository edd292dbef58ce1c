"""Small helpers for the pages' forms: a widget with its tooltip, a field with a chooser button,
a list of sources that says why one is unavailable."""

from __future__ import annotations

from PySide6 import QtCore, QtWidgets

REASON_ROLE = QtCore.Qt.ItemDataRole.UserRole + 1  # an item's reason for being unavailable


def tip(widget: QtWidgets.QWidget, text: str) -> QtWidgets.QWidget:
    """``widget`` with ``text`` as its tooltip (so a form builds a widget in one expression)."""
    widget.setToolTip(text)
    return widget


def bare_column(widget: QtWidgets.QWidget | None = None) -> tuple[QtWidgets.QWidget, QtWidgets.QVBoxLayout]:
    """``widget`` (a new one when None) with a vertical layout without margins, as a page's
    panes nest: (the widget, its layout)."""
    widget = widget if widget is not None else QtWidgets.QWidget()
    layout = QtWidgets.QVBoxLayout(widget)
    layout.setContentsMargins(0, 0, 0, 0)
    return widget, layout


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


def sources_combo(infos, text: str) -> QtWidgets.QComboBox:
    """A combo box of sources (``name``, ``available``, ``reason``, ``description`` each): an
    unavailable one is disabled, marked, and carries its reason (tooltip and ``REASON_ROLE``)."""
    combo = tip(QtWidgets.QComboBox(), text)
    for info in infos:
        combo.addItem(info.name if info.available else f"{info.name} (unavailable)", info.name)
        item = combo.model().item(combo.count() - 1)
        item.setToolTip(info.reason or info.description)
        item.setEnabled(info.available)
        item.setData(info.reason, REASON_ROLE)
    return combo


def reason_label() -> QtWidgets.QLabel:
    """The line under a sources combo that says why the chosen source cannot be used."""
    label = QtWidgets.QLabel()
    label.setWordWrap(True)
    label.setStyleSheet("color: #d08070;")
    return label
