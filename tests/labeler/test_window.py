"""The Label page in the shell (offscreen, no 3D): browse, mouse edits on the label track, keys, QA, video."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PySide6 import QtCore, QtGui

from labeler.ui.page import LabelPage
from studio.app import StudioWindow
from tests.labeler.synth import gesture_stream, mocap_file, write_gestures
from tests.studio.helpers import discard_all, studio_window
from touche.data import Dataset
from touche.ui.timeline import AXIS_W

# the offscreen platform cannot resize docks to their size hints; harmless
pytestmark = pytest.mark.qt_log_ignore("This plugin does not support propagateSizeHints")



def px_of(track, frame: int) -> int:
    src = track.source
    w = track.width() - AXIS_W
    return int(round(AXIS_W + (frame / src.fps - src.x0) / (src.x1 - src.x0) * w))


def open_window(qtbot, path: Path) -> LabelPage:
    """The Label page alone in the shell (as ``touche label`` shows it), on ``path``."""
    win = studio_window(qtbot, path, with_3d=False, pages=("Label",))
    return win.pages["Label"]


def test_drag_a_boundary_then_undo_and_redo(qtbot, gfile: Path) -> None:
    w = open_window(qtbot, gfile)
    s, track = w.session, w.timeline.labels
    stop0 = int(s.segments("a")["stop"][0])
    y = track.height() // 2
    x0 = px_of(track, stop0)
    x1 = px_of(track, stop0 + 30)  # into the gap before the next segment, whatever the window's width
    qtbot.mousePress(track, QtCore.Qt.MouseButton.LeftButton, pos=QtCore.QPoint(x0, y))
    qtbot.mouseMove(track, QtCore.QPoint(x1, y))
    qtbot.mouseRelease(track, QtCore.Qt.MouseButton.LeftButton, pos=QtCore.QPoint(x1, y))
    moved = int(s.segments("a")["stop"][0])
    assert moved > stop0 + 5 and s.history == ["move boundary (a)"]
    assert moved == track.frame_at_px(x1)
    qtbot.keyClick(w, QtCore.Qt.Key.Key_Z, QtCore.Qt.KeyboardModifier.ControlModifier)
    assert int(s.segments("a")["stop"][0]) == stop0
    qtbot.keyClick(w, QtCore.Qt.Key.Key_Y, QtCore.Qt.KeyboardModifier.ControlModifier)
    assert int(s.segments("a")["stop"][0]) == moved


def test_draw_a_segment_select_and_edit_with_keys(qtbot, gfile: Path) -> None:
    w = open_window(qtbot, gfile)
    s, track = w.session, w.timeline.labels
    n0 = len(s.segments("a"))
    y = track.height() // 2
    a = px_of(track, 5)
    z = px_of(track, 35)
    qtbot.keyClick(w, QtCore.Qt.Key.Key_4)  # the class new segments get
    qtbot.mousePress(track, QtCore.Qt.MouseButton.LeftButton, pos=QtCore.QPoint(a, y))
    qtbot.mouseMove(track, QtCore.QPoint(z, y))
    qtbot.mouseRelease(track, QtCore.Qt.MouseButton.LeftButton, pos=QtCore.QPoint(z, y))
    seg = s.segments("a")
    assert len(seg) == n0 + 1 and int(seg["label"][0]) == 4 and int(seg["start"][0]) == track.frame_at_px(a)
    # click inside the second segment selects it; then keys edit it
    mid = (int(seg["start"][1]) + int(seg["stop"][1])) // 2
    qtbot.mouseClick(track, QtCore.Qt.MouseButton.LeftButton, pos=QtCore.QPoint(px_of(track, mid), y))
    assert w.model.selected == 1
    qtbot.keyClick(w, QtCore.Qt.Key.Key_7)
    assert int(s.segments("a")["label"][1]) == 7
    qtbot.keyClick(w, QtCore.Qt.Key.Key_B)
    assert int(s.segments("a")["flags"][1]) & 16
    w.model.set_playhead(mid)
    qtbot.keyClick(w, QtCore.Qt.Key.Key_S)
    assert len(s.segments("a")) == n0 + 2
    qtbot.keyClick(w, QtCore.Qt.Key.Key_M)
    assert len(s.segments("a")) == n0 + 1
    qtbot.keyClick(w, QtCore.Qt.Key.Key_Delete)
    assert len(s.segments("a")) == n0
    qtbot.keyClick(w, QtCore.Qt.Key.Key_B, QtCore.Qt.KeyboardModifier.ShiftModifier)
    assert s.state("a").flags == ("bad",)
    w.save()
    with Dataset.open(gfile) as ds:
        ds.check()
        assert ds.info("a")["flags"] == ["bad"]


def test_progress_drag_keeps_a_monotonic_curve(qtbot, gfile: Path) -> None:
    w = open_window(qtbot, gfile)
    s, pc = w.session, w.timeline.progress
    seg = s.segments("a")
    f = int(seg["start"][1]) + 10
    x = px_of(pc, f)
    y = int(pc.height() * 0.2)
    qtbot.mousePress(pc, QtCore.Qt.MouseButton.LeftButton, pos=QtCore.QPoint(x, y))
    qtbot.mouseRelease(pc, QtCore.Qt.MouseButton.LeftButton, pos=QtCore.QPoint(x, y))
    c = s.curve("a", 1)
    k = pc._at(QtGui.QMouseEvent(QtCore.QEvent.Type.MouseButtonPress, QtCore.QPointF(x, y), QtCore.QPointF(x, y),
                                 QtCore.Qt.MouseButton.LeftButton, QtCore.Qt.MouseButton.LeftButton,
                                 QtCore.Qt.KeyboardModifier.NoModifier))[0] - int(seg["start"][1])
    assert c[k] > 0.7 and np.all(np.diff(c) >= 0) and c[-1] == 1


def test_playback_transport_and_help(qtbot, gfile: Path) -> None:
    w = open_window(qtbot, gfile)
    m = w.model
    qtbot.keyClick(w, QtCore.Qt.Key.Key_Right)
    qtbot.keyClick(w, QtCore.Qt.Key.Key_Right)
    assert m.playhead == 2
    qtbot.keyClick(w, QtCore.Qt.Key.Key_Right, QtCore.Qt.KeyboardModifier.ShiftModifier)
    assert m.playhead == 92
    qtbot.keyClick(w, QtCore.Qt.Key.Key_BracketRight)
    assert m.speed == 2.0
    qtbot.keyClick(w, QtCore.Qt.Key.Key_Space)
    assert m.playing
    qtbot.waitUntil(lambda: m.playhead > 120, timeout=3000)
    qtbot.keyClick(w, QtCore.Qt.Key.Key_Space)
    assert not m.playing
    qtbot.keyClick(w, QtCore.Qt.Key.Key_F1)
    assert w.help.isVisible()
    qtbot.keyClick(w, QtCore.Qt.Key.Key_F1)
    assert not w.help.isVisible()
    qtbot.keyClick(w, QtCore.Qt.Key.Key_Question, QtCore.Qt.KeyboardModifier.ShiftModifier)
    assert w.help.isVisible()
    w.help.hide()
    qtbot.keyClick(w, QtCore.Qt.Key.Key_Tab)
    assert w.model.selected >= 0
    first = w.model.selected
    qtbot.keyClick(w, QtCore.Qt.Key.Key_Right, QtCore.Qt.KeyboardModifier.AltModifier)
    assert w.model.selected == first + 1
    span = m.x1 - m.x0
    qtbot.keyClick(w, QtCore.Qt.Key.Key_Plus)
    assert m.x1 - m.x0 == pytest.approx(span / 1.5)
    qtbot.keyClick(w, QtCore.Qt.Key.Key_Minus)
    assert m.x1 - m.x0 == pytest.approx(span)


def test_browser_filter_and_qa_jump(qtbot, gfile: Path) -> None:
    w = open_window(qtbot, gfile)
    view = w.browser_view
    assert view.names() == ["a", "planted"]
    view.subject.setCurrentText("s01")
    assert view.names() == ["a", "planted"]
    w.run_qa()
    assert len(w.qa.entries) == 3
    qtbot.keyClick(w, QtCore.Qt.Key.Key_Q)
    e = w.qa.entries[0]
    assert w.stream == "planted" and w.model.selected == e["details"]["segment"]
    assert w.model.x0 <= e["start"] / 90 and e["stop"] / 90 <= w.model.x1


def test_mocap_file_opens(qtbot, tmp_path: Path) -> None:
    path = tmp_path / "m.h5"
    mocap_file(path)
    w = open_window(qtbot, path)
    assert w.browser_view.names() == ["clip0", "clip1"] and w.timeline.progress is None
    w.browser_view.streamActivated.emit("clip1")
    assert w.stream == "clip1" and len(w.timeline.plots) == 3


def test_reference_video_follows_the_playhead(qtbot, tmp_path: Path) -> None:
    import cv2
    import h5py

    path = tmp_path / "v.h5"
    write_gestures(path, [gesture_stream("a")])
    n_video = 40
    writer = cv2.VideoWriter(str(tmp_path / "a.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (64, 48))
    for k in range(n_video):
        frame = np.zeros((48, 64, 3), np.uint8)
        frame[:, :, 2] = 6 * k  # red rises with the frame index (BGR)
        writer.write(frame)
    writer.release()
    video_t = 0.25 + np.arange(n_video) / 30.0  # the webcam started 0.25 s after the stream
    with h5py.File(path, "r+") as f:
        f["streams/a"].create_dataset("video_t", data=video_t)
        f["streams/a"].attrs["video"] = "a.mp4"
    w = open_window(qtbot, path)
    assert w.video.shown == -1  # at t = 0 the video has not started
    w.model.set_playhead(int(round((video_t[10] + 0.01) * 90)))
    assert w.video.shown == 10
    red = int(w.video.frame_rgb[..., 0].mean())
    assert abs(red - 60) <= 6
    w.model.set_playhead(w.model.playhead + 3)  # 1/30 s later: the next video frame
    assert w.video.shown == 11


def test_context_menu_edits_a_segment(qtbot, gfile: Path) -> None:
    w = open_window(qtbot, gfile)
    s = w.session
    seg = s.segments("a")
    mid = int((seg["start"][2] + seg["stop"][2]) // 2)
    menu = w.segment_menu(2, mid)
    actions = {a.text(): a for a in menu.actions()}
    assert {"Class", "Split here", "Merge with next", "Delete", "Mark bad", "Re-derive progress",
            "Mark stream bad"} <= set(actions)
    actions["Split here"].trigger()
    assert len(s.segments("a")) == len(seg) + 1 and int(s.segments("a")["stop"][2]) == mid
    classes = {a.text(): a for a in w.segment_menu(2, mid).actions()}["Class"].menu()
    next(a for a in classes.actions() if a.text() == "left").trigger()
    assert int(s.segments("a")["label"][2]) == 7
    empty = {a.text(): a for a in w.segment_menu(-1, 2).actions()}
    next(a for t, a in empty.items() if t.startswith("Add a")).trigger()
    assert int(s.segments("a")["start"][0]) == 2


def test_progress_stroke_is_one_monotonic_edit(qtbot, gfile: Path) -> None:
    w = open_window(qtbot, gfile)
    s, pc = w.session, w.timeline.progress
    seg = s.segments("a")
    a, z = int(seg["start"][2]), int(seg["stop"][2])
    h = pc.height()
    pts = [(a + 5, 0.8), (a + 20, 0.5), (a + 35, 0.9)]  # dips: the stroke is kept non-decreasing
    qtbot.mousePress(pc, QtCore.Qt.MouseButton.LeftButton, pos=QtCore.QPoint(px_of(pc, pts[0][0]), int((h - 4) - 0.8 * (h - 8))))
    for f, v in pts[1:]:
        qtbot.mouseMove(pc, QtCore.QPoint(px_of(pc, f), int((h - 4) - v * (h - 8))))
    f, v = pts[-1]
    qtbot.mouseRelease(pc, QtCore.Qt.MouseButton.LeftButton, pos=QtCore.QPoint(px_of(pc, f), int((h - 4) - v * (h - 8))))
    assert s.history == ["set progress (a)"]
    c = s.curve("a", 2)
    assert np.all(np.diff(c) >= 0) and c[0] == 0 and c[-1] == 1
    assert c[10] == pytest.approx(0.8, abs=0.05) and c[34] == pytest.approx(0.9, abs=0.05)
    assert len(c) == z - a


def test_label_command_opens_the_window(qtbot, qapp, gfile: Path, monkeypatch) -> None:
    from PySide6 import QtWidgets

    from studio.cli import main

    seen = []

    def fake_exec(_app=None) -> int:  # instead of the event loop: look at what is on screen
        seen.extend(w for w in QtWidgets.QApplication.topLevelWidgets() if isinstance(w, StudioWindow) and w.isVisible())
        return 0

    monkeypatch.setattr(QtWidgets.QApplication, "exec", fake_exec)
    assert main(["label", str(gfile), "--no-3d"]) == 0
    assert len(seen) == 1 and list(seen[0].pages) == ["Label"]
    page = seen[0].pages["Label"]
    assert page.stream == "a" and page.scene is None and not seen[0].menuBar().findChildren(QtWidgets.QMainWindow)
    discard_all(seen[0])
    seen[0].close()
    seen[0].deleteLater()


def test_playhead_repaints_reuse_the_envelopes_until_the_data_changes(qtbot, gfile: Path) -> None:
    w = open_window(qtbot, gfile)
    m, view = w.model, w.timeline
    view.repaint()
    calls = []
    real = m.envelope
    m.envelope = lambda *a: calls.append(a) or real(*a)
    for f in range(5):
        m.set_playhead(100 + f)
        view.repaint()
    assert calls == []  # only the playhead moved
    w.session.delete("a", 0)
    view.repaint()
    assert len(calls) == len(view.plots)
    m.zoom(2.0)
    view.repaint()
    assert len(calls) == 2 * len(view.plots)


def test_a_dragged_boundary_stops_at_the_neighbour(qtbot, gfile: Path) -> None:
    w = open_window(qtbot, gfile)
    s, track = w.session, w.timeline.labels
    seg = s.segments("a")
    y = track.height() // 2
    x0 = px_of(track, int(seg["stop"][0]))
    far = px_of(track, int(seg["stop"][1]))  # well into the next segment
    qtbot.mousePress(track, QtCore.Qt.MouseButton.LeftButton, pos=QtCore.QPoint(x0, y))
    qtbot.mouseMove(track, QtCore.QPoint(far, y))
    qtbot.mouseRelease(track, QtCore.Qt.MouseButton.LeftButton, pos=QtCore.QPoint(far, y))
    assert int(s.segments("a")["stop"][0]) == int(seg["start"][1])
