"""The Label page's transport bar: play, frame steps, speed, loop, and where the playhead is.

Its readouts take the room the bar has and elide what does not fit (their size never follows
their text), so that what they say never changes the width the bar asks for: selecting a
segment or playing never reflows the panels around it.
"""

from __future__ import annotations

from PySide6 import QtCore, QtGui, QtWidgets

from touche.ui.forms import bare_column

SPEEDS = (0.125, 0.25, 0.5, 1.0, 2.0, 4.0)


class Readout(QtWidgets.QLabel):
    """A label whose size ignores its text: it shows what fits (elided; the full text is its tooltip)."""

    def __init__(self, min_chars: int, tip: str, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        font = QtGui.QFontDatabase.systemFont(QtGui.QFontDatabase.SystemFont.FixedFont)
        self.setFont(font)
        self.setMinimumWidth(QtGui.QFontMetrics(font).horizontalAdvance("0" * min_chars))
        self.setSizePolicy(QtWidgets.QSizePolicy.Policy.Ignored, QtWidgets.QSizePolicy.Policy.Preferred)
        self._tip = tip
        self._full = ""
        self.setToolTip(tip)

    def set_text(self, text: str) -> None:
        if text != self._full:
            self._full = text
            self.setToolTip(f"{self._tip}\n{text}" if text else self._tip)
            self._elide()

    def resizeEvent(self, event) -> None:
        super().resizeEvent(event)
        self._elide()

    def _elide(self) -> None:
        metrics = QtGui.QFontMetrics(self.font())
        self.setText(metrics.elidedText(self._full, QtCore.Qt.TextElideMode.ElideRight, max(0, self.width() - 2)))

    @property
    def full_text(self) -> str:
        return self._full


class Transport(QtWidgets.QWidget):
    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        _, rows = bare_column(self)
        rows.setSpacing(1)
        bar = QtWidgets.QHBoxLayout()
        rows.addLayout(bar)
        self.play_button = QtWidgets.QPushButton("Play")
        self.play_button.setToolTip("play / pause (Space); with a segment selected, plays that segment")
        self.play_button.setFixedWidth(QtGui.QFontMetrics(self.play_button.font()).horizontalAdvance("Pause") + 28)
        self.back = QtWidgets.QPushButton("◀ frame")
        self.back.setToolTip("previous frame (Left; Shift+Left: one second)")
        self.forward = QtWidgets.QPushButton("frame ▶")
        self.forward.setToolTip("next frame (Right; Shift+Right: one second)")
        self.speed = QtWidgets.QComboBox()
        self.speed.addItems([f"{s:g}×" for s in SPEEDS])
        self.speed.setCurrentIndex(SPEEDS.index(1.0))
        self.speed.setToolTip("playback speed ([ slower, ] faster); playback follows the wall clock at any "
                              "speed and frame rate")
        self.loop = QtWidgets.QCheckBox("loop")
        self.loop.setToolTip("loop the selected segment, or the stream (L); off: playback stops at the end")
        speed_label = QtWidgets.QLabel("speed")
        speed_label.setToolTip(self.speed.toolTip())
        self.hint = Readout(8, "what playback just did")
        self.hint.setStyleSheet("color: #e0c070;")
        self.class_label = Readout(8, "the class that keys 1..8 give to a new segment")
        self.position = Readout(16, "frame / frames, stream time, class and progress under the playhead, selection")
        for w in (self.play_button, self.back, self.forward, speed_label, self.speed, self.loop):
            bar.addWidget(w)
        bar.addWidget(self.class_label, 2)
        bar.addWidget(self.position, 5)
        rows.addWidget(self.hint)

    @property
    def speed_value(self) -> float:
        return SPEEDS[self.speed.currentIndex()]

    def set_playing(self, playing: bool) -> None:
        self.play_button.setText("Pause" if playing else "Play")
