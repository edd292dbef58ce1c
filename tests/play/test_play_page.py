"""The Play page in the shell: the controls drive the session, hostile input gives one-line
dialogs, and (under Xvfb) a live fight is drawn, takes a slider live and is screenshotted."""

from __future__ import annotations

import os

import h5py
import numpy as np
import pytest
from PySide6 import QtWidgets

from play.presets import load_preset
from tests.studio.helpers import studio_window

pytestmark = [pytest.mark.qt_log_ignore("propagateSizeHints")]


def error_lines(win) -> list[str]:
    return [b.text() for b in win.findChildren(QtWidgets.QMessageBox, "errorDialog") if b.isVisible()]


def play_window(qtbot, *, with_3d: bool = False, size=(1000, 700)):
    win = studio_window(qtbot, page="Play", with_3d=with_3d, pages=("Train", "Play"), size=size)
    return win, win.pages["Play"]


def test_the_controls_drive_the_session_presets_sliders_and_the_run_folder(qtbot, smoke_run_folder):
    win, page = play_window(qtbot)
    s, c = page.session, page.controls
    win.show_page("Train")
    win.pages["Train"].openRequested.emit("Play", str(smoke_run_folder["run"]))  # the Train page's "Play this run"
    assert win.current_page() is page and not error_lines(win)
    assert s.gesture_run == smoke_run_folder["run"] / "gesture" and s.mocap == smoke_run_folder["mocap"]
    assert c.mocap.text() == str(smoke_run_folder["mocap"])
    c.preset.setCurrentIndex(c.preset.findData("A"))
    c.preset.activated.emit(c.preset.currentIndex())
    assert s.params == load_preset("A").planner
    assert c.sliders["attack_rate"].value == pytest.approx(1.0)
    c.sliders["p_counter"].slider.setValue(7)  # 0.35: a user's drag
    assert s.params.p_counter == pytest.approx(0.35) and s.edited and c.preset.currentData() == "custom"
    c.player.setCurrentIndex(c.player.findData("replay"))
    c.player_option.setText(str(smoke_run_folder["strikes"]))
    c.length.setValue(5)
    c.apply()
    assert s.player == f"replay:{smoke_run_folder['strikes']}" and s.seconds == 5.0
    assert not error_lines(win)


def test_hostile_input_gives_one_line_dialogs_and_the_page_stays_usable(qtbot, smoke_run_folder, tmp_path):
    win, page = play_window(qtbot)
    not_a_run = tmp_path / "photos"
    not_a_run.mkdir()
    bad_fight = tmp_path / "fight.h5"
    bad_fight.write_bytes(b"\x89HDF\r\n\x1a\n" + b"garbage" * 200)  # an HDF5 signature, then nothing
    fake_fight = tmp_path / "header.h5"  # says it is a fight, holds nothing: on to the Play page, refused there
    with h5py.File(fake_fight, "w") as h5:
        h5.attrs["kind"] = "fight"
    for path, says in ((tmp_path / "gone", "no such file"), (not_a_run, "holds no gesture bundle"),
                       (bad_fight, str(bad_fight)), (fake_fight, f"{fake_fight}: not a Touché file")):
        assert not win.open_path(path)
        (line,) = error_lines(win)
        assert says in line and "\n" not in line and "Traceback" not in line, line
        for box in win.findChildren(QtWidgets.QMessageBox, "errorDialog"):
            box.close()
    page.controls.replayRequested.emit(str(smoke_run_folder["mocap"]))  # Replay a fight…: a mocap file
    (line,) = error_lines(win)
    assert "expected a fight file" in line and page.session.mode == "idle"
    for box in win.findChildren(QtWidgets.QMessageBox, "errorDialog"):
        box.close()
    page.controls.run.setText(str(not_a_run))  # typed into the field
    page.start()
    (line,) = error_lines(win)
    assert "holds no gesture bundle" in line and not page.session.running
    for box in win.findChildren(QtWidgets.QMessageBox, "errorDialog"):
        box.close()
    bad_mocap = tmp_path / "mocap.h5"
    bad_mocap.write_bytes(b"not hdf5 " * 300)
    page.controls.run.setText(str(smoke_run_folder["run"]))
    page.controls.mocap.setText(str(bad_mocap))
    page.start()  # the worker fails to load it: its one line comes back
    qtbot.waitUntil(lambda: bool(error_lines(win)), timeout=60_000)
    (line,) = error_lines(win)
    assert str(bad_mocap) in line and "\n" not in line and "Traceback" not in line, line
    qtbot.waitUntil(lambda: not page.session.running and page.start_button.isEnabled(), timeout=10_000)
    assert page.session.mode == "error" and page.controls.run.isEnabled()


def _pixels_near(img, rgb, tol: int = 40) -> int:
    from PySide6.QtGui import QImage

    img = img.convertToFormat(QImage.Format.Format_RGB32)
    arr = np.frombuffer(img.constBits(), dtype=np.uint8, count=img.sizeInBytes())
    arr = arr.reshape(img.height(), img.bytesPerLine() // 4, 4)[:, : img.width(), 2::-1].astype(int)  # BGRA -> RGB
    return int(np.count_nonzero(np.abs(arr - np.array(rgb)).max(axis=2) < tol))


@pytest.mark.gl
def test_a_live_fight_on_the_page_is_drawn_takes_a_slider_live_and_shows_in_a_screenshot(qtbot, smoke_run_folder,
                                                                                        tmp_path):
    from play.hud import STATE_RGB
    from play.ui.play_page import PLAYER_BLADE

    win, page = play_window(qtbot, with_3d=True)
    s = page.session
    assert win.open_path(smoke_run_folder["run"])
    page.start()
    assert s.running, page.error.text()
    qtbot.waitUntil(lambda: s.frame is not None and s.frame.t > 2.5, timeout=90_000)
    page.controls.sliders["attack_rate"].slider.setValue(30)  # 1.5 /s, while it fights
    qtbot.waitUntil(lambda: any(e["type"] == "params" for e in s.events), timeout=10_000)
    (change,) = [e for e in s.events if e["type"] == "params"]
    assert change["attack_rate"] == 1.5 and page.controls.preset.currentData() == "custom"
    t = s.frame.t
    qtbot.waitUntil(lambda: s.frame.t > t + 1.0, timeout=10_000)  # still fighting, the GUI still drawing
    img = win.screenshot()
    img.save(str(tmp_path / "play_page.png"))
    if os.environ.get("TOUCHE_SCREENSHOT"):
        img.save(os.environ["TOUCHE_SCREENSHOT"])
    scene = page.scene.mapTo(win, page.scene.rect().topLeft())
    below = page.scene._legend.geometry().bottom() + 4  # the legend's dots have these colours too: left out
    view = img.copy(scene.x(), scene.y() + below, page.scene.width(), page.scene.height() - below)
    gold = tuple(round(255 * c) for c in PLAYER_BLADE[:3])
    assert _pixels_near(view, gold) > 40  # the player's blade
    assert _pixels_near(view, (235, 235, 235), tol=25) > 40  # the character's sword
    # the character's bones in its state's colour (a tight tolerance: the default bone colour and the
    # left hand's blue come within 40 of the approach grey and the defend blue)
    assert _pixels_near(view, STATE_RGB[s.frame.state], tol=16) > 250
    assert page.hud.state.text() and s.frame.state.upper() in page.hud.state.text()
    assert "parameters rate 1.5" in page.hud.events.text()  # the last events, the slider's change among them
    assert page.hud.counts.text().startswith("strikes ")
    page.stop()
    assert s.mode == "finished" and s.events[-1]["type"] == "end"
