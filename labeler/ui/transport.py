"""The Label page's transport bar: play, frame steps, speed, loop, and where the playhead is.

Its readouts have fixed widths (monospace, elided), so that what they say never changes the
width the bar asks for: selecting a segment or playing never reflows the panels around it.
"""

from __future__ import annotations

from PySide6 import QtCore, QtGui, QtWidgets

SPEEDS = (0.125, 0.25, 0.5, 1.0, 2.0, 4.0)


class Readout(QtWidgets.QLabel):
    """A label of fixed width that elides what does not fit (the full text is its tooltip)."""

    def __init__(self, chars: int, tip: str, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        font = QtGui.QFontDatabase.systemFont(QtGui.QFontDatabase.SystemFont.FixedFont)
        self.setFont(font)
        self.setFixedWidth(QtGui.QFontMetrics(font).horizontalAdvance("0" * chars) + 8)
        self.setSizePolicy(QtWidgets.QSizePolicy.Policy.Fixed, QtWidgets.QSizePolicy.Policy.Preferred)
        self._tip = tip
        self._full = ""
        self.setToolTip(tip)

    def set_text(self, text: str) -> None:
        if text == self._full:
            return
        self._full = text
        metrics = QtGui.QFontMetrics(self.font())
        self.setText(metrics.elidedText(text, QtCore.Qt.TextElideMode.ElideRight, self.width() - 8))
        self.setToolTip(f"{self._tip}\n{text}" if text else self._tip)

    @property
    def full_text(self) -> str:
        return self._full


class Transport(QtWidgets.QWidget):
    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        bar = QtWidgets.QHBoxLayout(self)
        bar.setContentsMargins(0, 0, 0, 0)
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
        self.hint = Readout(44, "what playback just did")
        self.hint.setStyleSheet("color: #e0c070;")
        self.class_label = Readout(24, "the class that keys 1..8 give to a new segment")
        self.position = Readout(58, "frame / frames, stream time, class and progress under the playhead, selection")
        for w in (self.play_button, self.back, self.forward, speed_label, self.speed, self.loop, self.hint):
            bar.addWidget(w)
        bar.addStretch(1)
        bar.addWidget(self.class_label)
        bar.addWidget(self.position)

    @property
    def speed_value(self) -> float:
        return SPEEDS[self.speed.currentIndex()]

    def set_playing(self, playing: bool) -> None:
        self.play_button.setText("Pause" if playing else "Play")
