"""``VideoPane``: the reference webcam video, following the playhead (opencv decoding)."""

from __future__ import annotations

import numpy as np
from PySide6 import QtCore, QtGui, QtWidgets

from labeler.video import VideoIndex


class VideoPane(QtWidgets.QLabel):
    """Shows the video frame at a stream time; reads on from the last frame when it can."""

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.setAlignment(QtCore.Qt.AlignmentFlag.AlignCenter)
        self.setMinimumSize(160, 120)
        self.setStyleSheet("background: #18191e; color: #888;")
        self._cap = None
        self._index: VideoIndex | None = None
        self._pos = -1  # index of the next frame the capture will return
        self.shown = -1  # index of the frame on screen
        self.set_video(None)

    def set_video(self, index: VideoIndex | None) -> None:
        if self._cap is not None:
            self._cap.release()
        self._cap, self._index, self._pos, self.shown = None, index, -1, -1
        if index is None:
            self.setText("no reference video")
            return
        import cv2  # decoding only where a video is shown

        self._cap = cv2.VideoCapture(str(index.path))
        if not self._cap.isOpened():
            self._cap = None
            self.setText(f"cannot open {index.path.name}")
            return
        self._pos = 0
        self.setText(index.path.name)

    def show_time(self, t: float) -> int:
        """Show the frame for stream time ``t``; returns its index (-1: none)."""
        if self._cap is None or self._index is None:
            return -1
        k = min(self._index.frame_at(t), self._index.n_frames - 1)
        if k < 0 or k == self.shown:
            return k
        import cv2

        if k != self._pos:
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, k)
        ok, frame = self._cap.read()
        if not ok:
            self._pos = -1
            return -1
        self._pos, self.shown = k + 1, k
        rgb = np.ascontiguousarray(frame[:, :, ::-1])
        h, w = rgb.shape[:2]
        img = QtGui.QImage(rgb.data, w, h, 3 * w, QtGui.QImage.Format.Format_RGB888).copy()
        self.setPixmap(QtGui.QPixmap.fromImage(img).scaled(
            self.size(), QtCore.Qt.AspectRatioMode.KeepAspectRatio, QtCore.Qt.TransformationMode.SmoothTransformation))
        self.frame_rgb = rgb
        return k

    def closeEvent(self, ev) -> None:
        self.set_video(None)
        super().closeEvent(ev)
