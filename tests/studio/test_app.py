"""The application shell: one menu bar over the registered pages, the questions that keep work
safe, every error in a dialog, and long work off the GUI thread."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from PySide6 import QtCore, QtWidgets

from studio import pages as registry
from tests.data.helpers import make_stream
from tests.studio.helpers import Button, answer_next_question, studio_window
from touche.data import Dataset

pytestmark = pytest.mark.qt_log_ignore("propagateSizeHints")  # the offscreen platform's limitation


def write_gestures(path: Path, names=("take1",)) -> Path:
    with Dataset.create(path, "gestures") as ds:
        for name in names:
            ds.write_stream(make_stream(name))
    return path


@pytest.fixture
def dataset(tmp_path) -> Path:
    return write_gestures(tmp_path / "g.h5")


def error_boxes(win) -> list[QtWidgets.QMessageBox]:
    return [b for b in win.findChildren(QtWidgets.QMessageBox, "errorDialog") if b.isVisible()]


def test_the_shell_hosts_every_registered_page_under_one_menu_bar(qtbot, dataset):
    win = studio_window(qtbot, with_3d=False)
    assert [win.tabs.tabText(i) for i in range(win.tabs.count())] == list(registry.page_names())
    assert not win.findChildren(QtWidgets.QMainWindow)  # no window nested in a page
    titles = [a.text() for a in win.menuBar().actions() if a.text()]
    assert titles[:2] == ["&File", "&Edit"] and titles[-2:] == ["&Pages", "&Help"]
    win.show_page("Import")
    assert win.current_page() is win.pages["Import"] and win.windowTitle() == "Import — Touché Studio"
    assert win.open_path(dataset)
    assert win.current_page() is win.pages["Label"]
    labels = [a.text() for a in win.menuBar().actions() if a.text()]
    assert "&Label" in labels and "&Playback" in labels  # the current page's own menus, only while current
    win.show_page("Record")
    assert "&Label" not in [a.text() for a in win.menuBar().actions()]
    assert str(dataset.resolve()) in win.recent_files()
    with pytest.raises(ValueError):
        win.show_page("Nope")


@pytest.mark.parametrize("content", [b"this is not HDF5 at all\n" * 40, "truncated"])
def test_a_bad_file_gives_a_one_line_dialog_and_the_app_stays_up(qtbot, tmp_path, dataset, content):
    bad = tmp_path / "bad.h5"
    bad.write_bytes(dataset.read_bytes()[:3000] if content == "truncated" else content)
    win = studio_window(qtbot, with_3d=False)
    assert not win.open_path(bad)
    (box,) = error_boxes(win)
    assert str(bad) in box.text() and "\n" not in box.text()
    box.close()
    assert win.open_path(dataset) and win.pages["Label"].stream == "take1"  # still working


def test_title_shows_the_file_and_a_star_for_unsaved_edits(qtbot, dataset):
    win = studio_window(qtbot, dataset, with_3d=False)
    page = win.pages["Label"]
    assert win.windowTitle() == "g.h5 — Label — Touché Studio"
    page.session.set_class("take1", 0, 7)
    assert win.windowTitle() == "g.h5* — Label — Touché Studio" and win.undo_action.isEnabled()
    win.undo_action.trigger()
    assert win.windowTitle() == "g.h5 — Label — Touché Studio"


def test_open_and_quit_shortcuts_work_on_every_page(qtbot, dataset, monkeypatch):
    asked = []
    monkeypatch.setattr(QtWidgets.QFileDialog, "getOpenFileNames", lambda *a, **k: asked.append(a) or ([], ""))
    win = studio_window(qtbot, dataset, with_3d=False)
    for name in win.pages:
        win.show_page(name)
        qtbot.keyClick(win.current_page(), QtCore.Qt.Key.Key_O, QtCore.Qt.KeyboardModifier.ControlModifier)
        assert len(asked) == list(win.pages).index(name) + 1, name
    qtbot.keyClick(win.current_page(), QtCore.Qt.Key.Key_Q, QtCore.Qt.KeyboardModifier.ControlModifier)
    assert not win.isVisible()


def test_unsaved_edits_are_asked_about_before_another_file_opens(qtbot, tmp_path, dataset):
    other = write_gestures(tmp_path / "other.h5", names=("b",))
    win = studio_window(qtbot, dataset, with_3d=False)
    page = win.pages["Label"]
    page.session.set_class("take1", 0, 7)
    seen: list[str] = []
    answer_next_question(qtbot, Button.Cancel, seen)
    assert not win.open_path(other)
    assert seen and "g.h5" in seen[0]
    assert page.document() == str(dataset) and page.is_modified()  # Cancel kept the edit
    answer_next_question(qtbot, Button.Save)
    assert win.open_path(other)
    assert page.document() == str(other) and not page.is_modified()
    with Dataset.open(dataset) as ds:
        assert int(ds.read_stream("take1").segments["label"][0]) == 7  # Save wrote it


def test_an_uncaught_exception_in_a_slot_is_logged_and_shown(qtbot, tmp_path):
    from studio.errors import ExceptionHook, log_path

    win = studio_window(qtbot, with_3d=False)
    hook = ExceptionHook(win)
    with qtbot.capture_exceptions() as caught:
        button = QtWidgets.QPushButton(win)
        button.clicked.connect(lambda: 1 / 0)
        button.click()
    assert caught  # what pytest-qt saw: the slot raised; now the application's hook handles it
    hook(*caught[0])
    (box,) = error_boxes(win)
    assert box.text().startswith("unexpected error: ZeroDivisionError") and str(log_path()) in box.text()
    assert "ZeroDivisionError" in log_path().read_text()
    assert win.isVisible()


def test_quit_during_a_recording_asks_first_and_cancel_keeps_it_going(qtbot, tmp_path):
    from collector.session import SessionConfig

    win = studio_window(qtbot, with_3d=False)
    page = win.show_page("Record")
    model = page.model
    model.config = SessionConfig(reps=2, countdown_s=0.5)
    page._refresh_form_from_model()
    page.out_path.setText(str(tmp_path / "rec.h5"))
    page.start()
    qtbot.waitUntil(lambda: model.status.frames > 90, timeout=30_000)
    seen: list[str] = []
    answer_next_question(qtbot, Button.Cancel, seen)
    win.close()
    assert seen and "recording is running" in seen[0]
    assert win.isVisible() and model.running  # nothing was stopped
    frames = model.status.frames
    qtbot.waitUntil(lambda: model.status.frames > frames + 90, timeout=30_000)
    answer_next_question(qtbot, Button.Yes)
    win.close()
    assert not win.isVisible() and not model.running
    stats = model.final_stats
    assert stats is not None
    with Dataset.open(tmp_path / "rec.h5") as ds:
        ds.check()
        (s,) = list(ds.streams())
    # every tick of the whole session is in the file, frame k at tick k (late by less than a
    # tick at most): the question stopped nothing
    k = np.arange(len(s.t))
    assert len(s.t) == stats["frames"] > 2 * 90 - 10
    assert (s.t >= k / 90 - 1e-4).all() and (s.t < (k + 1) / 90).all()


def test_import_runs_in_the_background_with_progress_and_cancel(qtbot, tmp_path):
    from tests.mocap.import_fixtures import write_take

    files = []
    for k in range(6):
        c3d, mapping = write_take(tmp_path / f"t{k}", name=f"walk{k}.c3d", n=600)
        files.append(c3d)
    win = studio_window(qtbot, with_3d=False)
    page = win.show_page("Import")
    session = page.session
    session.add_files(files, kind="walk")
    session.set_mapping(mapping)
    # the event loop's latency while the import runs, from a 10 ms timer: the CPU time the GUI
    # thread spent between two beats (its own stalls; not the time the OS gave to others on a
    # loaded machine), and the wall-clock lateness for the message
    busy, late = [], []
    last = [time.thread_time(), time.monotonic()]

    def beat() -> None:
        cpu, now = time.thread_time(), time.monotonic()
        busy.append(cpu - last[0])
        late.append(now - last[1] - 0.010)
        last[:] = [cpu, now]

    timer = QtCore.QTimer()
    timer.timeout.connect(beat)
    timer.start(10)
    page.import_button.click()
    assert session.running and page.cancel_button.isEnabled() and not page.import_button.isEnabled()
    qtbot.waitUntil(lambda: session.progress[0] >= 2, timeout=60_000)
    assert page.progress_bar.isVisible() and page.progress_bar.value() >= 2
    assert session.status(0) == "mapped" and "importing" in win.statusBar().currentMessage()
    page.cancel_button.click()
    qtbot.waitUntil(lambda: not session.running, timeout=30_000)
    timer.stop()
    done = session.progress[0]
    assert 2 <= done < len(files)  # stopped before the end, the takes done so far kept
    assert [session.status(i) for i in range(done)] == ["mapped"] * done
    assert session.status(len(files) - 1) == "not imported"
    assert max(busy[5:]) < 0.100, f"the GUI thread worked {max(busy[5:]) * 1e3:.0f} ms in one go " \
        f"(worst wall-clock lateness {max(late[5:]) * 1e3:.0f} ms)"
    assert page.is_modified()
    assert page.save_as(tmp_path / "out.h5") and not page.is_modified()
    with Dataset.open(tmp_path / "out.h5") as ds:
        assert len(ds.names()) == done


@pytest.mark.gl
def test_edit_then_open_another_file_asks_and_the_shortcuts_work(qtbot, tmp_path, dataset, monkeypatch):
    """A new user's session end to end under Xvfb, with every page's 3D view."""
    other = write_gestures(tmp_path / "other.h5", names=("b",))
    win = studio_window(qtbot, dataset, with_3d=True, size=(1400, 900))
    page = win.pages["Label"]
    qtbot.keyClick(page, QtCore.Qt.Key.Key_Tab)  # select the first segment
    qtbot.keyClick(page, QtCore.Qt.Key.Key_6)  # and relabel it with the keyboard
    assert page.is_modified() and win.windowTitle().startswith("g.h5*")
    seen: list[str] = []
    answer_next_question(qtbot, Button.Cancel, seen)
    win.open_path(other)
    assert seen and page.document() == str(dataset) and page.is_modified()
    answer_next_question(qtbot, Button.Save)
    win.open_path(other)
    assert page.document() == str(other) and win.windowTitle() == "other.h5 — Label — Touché Studio"
    with Dataset.open(dataset) as ds:
        assert int(ds.read_stream("take1").segments["label"][0]) == 6
    opened = []
    monkeypatch.setattr(QtWidgets.QFileDialog, "getOpenFileNames", lambda *a, **k: opened.append(1) or ([], ""))
    for name in win.pages:
        win.show_page(name)
        qtbot.keyClick(win.current_page(), QtCore.Qt.Key.Key_O, QtCore.Qt.KeyboardModifier.ControlModifier)
    assert len(opened) == len(win.pages)
    img = win.screenshot()
    img.save(str(tmp_path / "shell.png"))
    assert img.width() >= 1000
    qtbot.keyClick(win.current_page(), QtCore.Qt.Key.Key_Q, QtCore.Qt.KeyboardModifier.ControlModifier)
    assert not win.isVisible()
