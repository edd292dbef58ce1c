"""Under Xvfb: open a dataset, move a boundary with the mouse, undo, and take a screenshot."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from PySide6 import QtCore

from tests.labeler.synth import planted_stream, write_gestures
from tests.studio.helpers import studio_window
from touche.ui.timeline import AXIS_W

pytestmark = pytest.mark.gl


@pytest.fixture(autouse=True)
def fresh_gl_programs():
    """pyqtgraph 0.14 caches each GL item's shader program on the class, across contexts; a
    program compiled for a window that is gone is invalid in the next one. Forget them."""
    from pyqtgraph.opengl.items import GLImageItem, GLLinePlotItem, GLScatterPlotItem, GLVolumeItem

    items = (GLImageItem.GLImageItem, GLLinePlotItem.GLLinePlotItem, GLScatterPlotItem.GLScatterPlotItem,
             GLVolumeItem.GLVolumeItem)
    for k in items:
        k._shaderProgram = None
    yield
    for k in items:
        k._shaderProgram = None


def _array(img) -> np.ndarray:
    img = img.convertToFormat(img.Format.Format_RGB888)
    ptr = img.constBits()
    a = np.frombuffer(ptr, np.uint8, img.sizeInBytes()).reshape(img.height(), img.bytesPerLine())
    return a[:, : 3 * img.width()].reshape(img.height(), img.width(), 3).copy()


def test_mouse_edit_undo_and_screenshot(qtbot, tmp_path: Path) -> None:
    path = tmp_path / "g.h5"
    stream, _ = planted_stream()
    write_gestures(path, [stream])
    win = studio_window(qtbot, path, pages=("Label",), size=(1400, 900))
    w = win.pages["Label"]
    s, track = w.session, w.timeline.labels
    start1 = int(s.segments("planted")["start"][1])
    m = w.model

    def px(frame: int) -> int:
        return int(round(AXIS_W + (frame / m.fps - m.x0) / (m.x1 - m.x0) * (track.width() - AXIS_W)))

    y = track.height() // 2
    qtbot.mousePress(track, QtCore.Qt.MouseButton.LeftButton, pos=QtCore.QPoint(px(start1), y))
    qtbot.mouseMove(track, QtCore.QPoint(px(start1) - 25, y))
    qtbot.mouseRelease(track, QtCore.Qt.MouseButton.LeftButton, pos=QtCore.QPoint(px(start1) - 25, y))
    moved = int(s.segments("planted")["start"][1])
    assert moved < start1 - 5
    qtbot.keyClick(w, QtCore.Qt.Key.Key_Z, QtCore.Qt.KeyboardModifier.ControlModifier)
    assert int(s.segments("planted")["start"][1]) == start1
    # a frame inside a gesture, so that the 3D view shows a swing in progress
    w.model.select(1)
    w.model.set_playhead(start1 + 30)
    qtbot.wait(200)
    img = win.screenshot()
    img.save(str(tmp_path / "labeler.png"))
    if os.environ.get("LABELER_SCREENSHOT"):
        img.save(os.environ["LABELER_SCREENSHOT"])
    a = _array(img)
    # the 3D view drew something besides its background, and so did the label track
    pos = w.scene.mapTo(win, QtCore.QPoint(0, 0))
    scene = a[pos.y(): pos.y() + w.scene.height(), pos.x(): pos.x() + w.scene.width()]
    assert len(np.unique(scene.reshape(-1, 3), axis=0)) > 20
    tpos = track.mapTo(win, QtCore.QPoint(0, 0))
    band = a[tpos.y() + track.height() // 2, tpos.x() + AXIS_W: tpos.x() + track.width()]
    assert len(np.unique(band, axis=0)) >= 4  # several class colours in view


def test_mocap_clip_shows_the_skeleton(qtbot, tmp_path: Path) -> None:
    from tests.labeler.synth import mocap_file

    path = tmp_path / "m.h5"
    mocap_file(path)
    win = studio_window(qtbot, path, pages=("Label",), active=False)
    w = win.pages["Label"]
    w.model.set_playhead(30)
    qtbot.wait(100)
    scene = _array(w.scene.grab_image())
    assert len(np.unique(scene.reshape(-1, 3), axis=0)) > 20
    assert w.position.text().startswith("frame 30 / 60")
