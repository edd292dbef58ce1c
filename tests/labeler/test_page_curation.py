"""What curators hit on the Label page (offscreen, in the shell): playback on the wall clock at
every speed and frame rate, the end of a segment, saving, the QA panel, the browser, layout,
the page with no file, multi-selection, the prompted class, tooltips."""

from __future__ import annotations

import time

import numpy as np
import pytest
from PySide6 import QtCore, QtWidgets

from labeler.ui.transport import SPEEDS
from tests.labeler.synth import gesture_stream, mocap_file, write_gestures
from tests.labeler.test_window import open_window, px_of
from tests.studio.helpers import studio_window
from touche.data import Dataset, SegmentFlag

pytestmark = pytest.mark.qt_log_ignore("propagateSizeHints")  # the offscreen platform's limitation
Qt = QtCore.Qt



@pytest.mark.parametrize("fps", [30, 90])
@pytest.mark.parametrize("speed", [0.5, 1.0, 2.0, 4.0])
def test_playback_moves_by_the_wall_clock_at_every_speed_and_frame_rate(qtbot, tmp_path, speed, fps):
    path = tmp_path / f"p{fps}.h5"
    if fps == 30:
        mocap_file(path, n=900)  # mocap clips at 30 fps
    else:
        write_gestures(path, [gesture_stream("a")])
    w = open_window(qtbot, path)
    m = w.model
    assert m.fps == fps and m.n_frames > 4 * fps
    w.speed.setCurrentIndex(SPEEDS.index(speed))
    t0 = time.monotonic()
    w.toggle_play()
    qtbot.wait(1000)
    w.toggle_play()  # the pause shows the frame of this moment
    elapsed = time.monotonic() - t0
    assert not m.playing
    expected = elapsed * speed * fps
    assert abs(m.playhead - expected) <= 2, (m.playhead, expected, elapsed)


def test_playback_stops_at_the_end_of_the_selected_segment_with_a_hint_or_loops(qtbot, gfile):
    w = open_window(qtbot, gfile)
    m, s = w.model, w.session
    seg = s.segments("a")
    m.select(1)
    w.speed.setCurrentIndex(SPEEDS.index(4.0))
    w.toggle_play()
    qtbot.waitUntil(lambda: not m.playing, timeout=5000)
    assert m.playhead == int(seg["stop"][1]) - 1 and m.ended == "segment"
    assert "end of the selected segment" in w.transport.hint.full_text
    w.toggle_play()  # again: from the segment's start
    assert m.playing and m.playhead == int(seg["start"][1]) and w.transport.hint.full_text == ""
    w.loop.setChecked(True)
    qtbot.wait(int(1000 * 1.5 * (seg["stop"][1] - seg["start"][1]) / 90 / 4))  # past its end, looping
    assert m.playing and int(seg["start"][1]) <= m.playhead < int(seg["stop"][1])
    w.toggle_play()


def test_saving_keeps_the_stream_view_playhead_and_selection(qtbot, gfile, tmp_path):
    w = open_window(qtbot, gfile)
    w.browser_view.streamActivated.emit("planted")
    m = w.model
    m.set_view(3.0, 7.5)
    m.set_playhead(400, follow=False)
    m.select(2, jump=False)
    m.select(4, jump=False, mode="toggle")
    w.set_class(6)
    for save in (w.save, lambda: w.save_as(tmp_path / "copy.h5")):
        assert save()
        m = w.model
        assert w.stream == "planted" and (m.x0, m.x1) == pytest.approx((3.0, 7.5))
        assert m.playhead == 400 and m.selected_indices() == [2, 4]
        assert w.browser_view.current == "planted"
    assert w.document() == str(tmp_path / "copy.h5")


def test_qa_panel_shows_reasons_in_full_and_clears_on_a_new_file(qtbot, gfile, tmp_path):
    w = open_window(qtbot, gfile)
    w.run_qa()
    qtbot.keyClick(w, Qt.Key.Key_Q)
    e = w.qa.entries[0]
    text = w.qa.details.text()
    for reason in e["reasons"]:
        assert reason in text
    assert "blade tip travels" in text or "flags" in text  # what each reason means, not only its name
    assert "travels" in w.qa.list.topLevelItem(0).toolTip(3) or w.qa.list.topLevelItem(0).toolTip(3)
    other = tmp_path / "other.h5"
    write_gestures(other, [gesture_stream("b")])
    w.open_file(other)
    assert w.qa.entries == [] and w.qa.details.text() == "" and w.qa.summary.text() == "not run yet"


def test_the_browser_highlights_the_open_stream(qtbot, gfile):
    w = open_window(qtbot, gfile)
    view = w.browser_view
    rows = {view.table.item(i, 0).text(): i for i in range(view.table.rowCount())}

    def is_open(name):
        item = view.table.item(rows[name], 0)
        return item.font().bold() and item.isSelected()

    assert is_open("a") and not is_open("planted")
    view.table.cellClicked.emit(rows["planted"], 0)
    assert w.stream == "planted" and is_open("planted") and not is_open("a")


def test_selecting_a_segment_does_not_reflow_the_panels(qtbot, gfile):
    win = studio_window(qtbot, gfile, with_3d=False, pages=("Label",), size=(1100, 700))
    w = win.pages["Label"]
    qtbot.wait(50)
    before = (w.sides.sizes(), w.timeline.geometry(), w.qa.geometry(), w.transport.position.geometry())
    for i in (0, 5, 3):
        w.model.select(i)
        w.model.select(i + 1, jump=False, mode="toggle")
        QtWidgets.QApplication.processEvents()
        after = (w.sides.sizes(), w.timeline.geometry(), w.qa.geometry(), w.transport.position.geometry())
        assert after == before
    assert "2 segments" in w.transport.position.full_text


def test_with_no_file_the_page_says_what_to_do(qtbot, tmp_path):
    win = studio_window(qtbot, with_3d=False, pages=("Label",))
    w = win.pages["Label"]
    assert w.empty_hint.isVisible() and "Open" in w.open_button.text()
    assert "File &gt; Open" in w.empty_hint.findChild(QtWidgets.QLabel).text()
    path = tmp_path / "g.h5"
    write_gestures(path, [gesture_stream("a")])
    opened = []
    w.openRequested.connect(lambda page, p: opened.append((page, p)))
    QtWidgets.QFileDialog.getOpenFileName = lambda *a, **k: (str(path), "")  # the user picks the file
    try:
        w.open_button.click()
    finally:
        del QtWidgets.QFileDialog.getOpenFileName
    assert opened == [("Label", str(path))] and win.current_page().document() == str(path)
    assert not w.empty_hint.isVisible()
    qtbot.waitUntil(w.timeline.isVisible, timeout=2000)


def test_several_segments_are_relabelled_flagged_and_deleted_in_one_edit_each(qtbot, gfile):
    w = open_window(qtbot, gfile)
    s, track = w.session, w.timeline.labels
    seg = s.segments("a").copy()
    y = track.height() // 2
    mid = lambda i: px_of(track, (int(seg["start"][i]) + int(seg["stop"][i])) // 2)  # noqa: E731
    qtbot.mouseClick(track, Qt.MouseButton.LeftButton, pos=QtCore.QPoint(mid(0), y))
    qtbot.mouseClick(track, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.ControlModifier, QtCore.QPoint(mid(2), y))
    assert w.model.selected_indices() == [0, 2]
    qtbot.mouseClick(track, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.ShiftModifier, QtCore.QPoint(mid(4), y))
    assert w.model.selected_indices() == [2, 3, 4]
    qtbot.mouseClick(track, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.ControlModifier, QtCore.QPoint(mid(3), y))
    assert w.model.selected_indices() == [2, 4]
    qtbot.keyClick(w, Qt.Key.Key_7)
    assert s.segments("a")["label"][[2, 4]].tolist() == [7, 7] and s.history == ["set class (a)"]
    qtbot.keyClick(w, Qt.Key.Key_B)
    assert np.all(s.segments("a")["flags"][[2, 4]] & SegmentFlag.BAD) and len(s.history) == 2
    menu = w.segment_menu(4, int(seg["start"][4]) + 3)
    flags = {a.text(): a for a in {a.text(): a for a in menu.actions()}["Flags"].menu().actions()}
    assert flags["bad"].isChecked()
    flags["wrong direction"].trigger()
    assert np.all(s.segments("a")["flags"][[2, 4]] & SegmentFlag.WRONG_DIRECTION) and len(s.history) == 3
    qtbot.keyClick(w, Qt.Key.Key_Delete)
    assert len(s.segments("a")) == len(seg) - 2 and len(s.history) == 4
    w.undo()
    assert s.segments("a")["label"][[2, 4]].tolist() == [7, 7] and len(s.segments("a")) == len(seg)
    for _ in range(3):
        w.undo()
    assert s.segments("a").tolist() == seg.tolist()


def test_the_prompted_class_is_editable(qtbot, gfile):
    w = open_window(qtbot, gfile)
    s = w.session
    w.model.select(1, jump=False)
    w.model.select(2, jump=False, mode="toggle")
    menu = {a.text(): a for a in w.segment_menu(2, int(s.segments("a")["start"][2]) + 2).actions()}
    prompted = {a.text(): a for a in menu["Prompted"].menu().actions()}
    assert "none" in prompted
    prompted["down_left"].trigger()
    assert s.segments("a")["prompted"][[1, 2]].tolist() == [6, 6] and s.history == ["set prompted (a)"]
    w.set_prompted(0)
    assert s.segments("a")["prompted"][[1, 2]].tolist() == [0, 0]
    w.save()
    with Dataset.open(gfile) as ds:
        ds.check()
        assert ds.read_stream("a").segments["prompted"][[1, 2]].tolist() == [0, 0]


def test_every_control_has_a_tooltip(qtbot, gfile):
    w = open_window(qtbot, gfile)
    kinds = (QtWidgets.QAbstractButton, QtWidgets.QComboBox, QtWidgets.QLineEdit, QtWidgets.QAbstractSpinBox,
             QtWidgets.QAbstractItemView)
    inner = (QtWidgets.QComboBox, QtWidgets.QAbstractSpinBox, QtWidgets.QAbstractItemView)

    def ancestors(x):
        p = x.parentWidget()
        while p is not None and p is not w:
            yield p
            p = p.parentWidget()

    controls = [x for x in w.findChildren(QtWidgets.QWidget) if isinstance(x, kinds)
                and not any(isinstance(a, inner) for a in ancestors(x))]
    controls += [w.timeline.labels, w.timeline.progress, *w.timeline.plots]
    missing = [f"{type(x).__name__} {getattr(x, 'text', lambda: '')()}" for x in controls if not x.toolTip()]
    assert len(controls) > 10 and not missing, missing
