"""The Record page's controls (offscreen, no 3D view): keys with a field focused, pause, stopping
early, the saved file, flag names, the HID and replay forms, tooltips."""

from __future__ import annotations

import pytest
from PySide6 import QtCore, QtWidgets

from collector.record_model import RecordModel
from collector.session import SessionConfig, Subject
from collector.ui.record_page import RecordPage
from collector.ui.record_widgets import take_text
from touche.data import Dataset, SegmentFlag

Qt = QtCore.Qt
pytestmark = pytest.mark.qt_log_ignore("propagateSizeHints")  # the offscreen platform's limitation


def _page(qtbot, tmp_path, **config) -> RecordPage:
    model = RecordModel(config=SessionConfig(**{"reps": 2, "countdown_s": 0.3, "gap_s": 0.5, **config}),
                        subject=Subject("s03"), out_path=tmp_path / "r.h5", speed=2.0, priority="normal")
    page = RecordPage(model, scene=False)
    qtbot.addWidget(page)
    page.resize(1300, 800)
    page.show()
    qtbot.waitExposed(page)
    page.activateWindow()
    qtbot.waitUntil(page.isActiveWindow, timeout=5000)
    return page


def test_keys_work_with_a_field_focused_pause_shows_its_state_and_esc_stops_early(qtbot, tmp_path):
    page = _page(qtbot, tmp_path)
    model = page.model
    page.form.notes.setFocus()
    qtbot.keyClicks(page.form.notes, "left knee")  # typing in a field types, the keys are letters there
    assert page.form.notes.text() == "left knee" and not model.running
    qtbot.keyClick(page.form.notes, Qt.Key.Key_Return, Qt.KeyboardModifier.ControlModifier)
    assert model.running, page.error.text()
    assert not page.form.notes.isEnabled() and page.hasFocus()
    qtbot.waitUntil(lambda: model.status.state in ("prompt", "take", "gap"), timeout=60_000)
    qtbot.keyClick(QtWidgets.QApplication.focusWidget(), Qt.Key.Key_P)
    qtbot.waitUntil(lambda: model.status.state == "paused", timeout=10_000)
    assert page.pause_button.isChecked() and page.pause_button.text() == "Resume (P)"
    assert page.state_label.text().startswith("Paused")
    qtbot.keyClick(QtWidgets.QApplication.focusWidget(), Qt.Key.Key_P)
    qtbot.waitUntil(lambda: model.status.state != "paused", timeout=10_000)
    assert not page.pause_button.isChecked() and page.pause_button.text() == "Pause (P)"
    qtbot.waitUntil(lambda: model.status.takes_done >= 1, timeout=60_000)
    qtbot.keyClick(QtWidgets.QApplication.focusWidget(), Qt.Key.Key_Escape)
    qtbot.waitUntil(lambda: not model.running and page.start_button.isEnabled(), timeout=20_000)
    st = model.status
    assert st.takes_done < st.takes_total == 16
    assert page.state_label.text() == f"Stopped early ({st.takes_done}/16 takes): saved"
    assert page.form.notes.isEnabled() and page.saved.text() == f"Saved to {tmp_path / 'r.h5'}"
    with qtbot.waitSignal(page.openRequested) as sig:
        page.open_label.click()
    assert sig.args == ["Label", str(tmp_path / "r.h5")]
    with Dataset.open(tmp_path / "r.h5") as ds:
        assert next(ds.streams()).attrs["notes"] == "left knee"
    page.close()


def test_flags_are_shown_by_name():
    take = {"index": 4, "start": 0, "stop": 45, "prompted": 3, "label": 2,
            "flags": int(SegmentFlag.WRONG_DIRECTION | SegmentFlag.REDO)}
    assert take_text(take) == "#5  up-right (asked right)  0.50 s  · redo, wrong direction"
    judged = dict(take, flags=0, recognised=True, begin_progress=0.314, **{"class": 2})
    assert take_text(judged).endswith("0.50 s  · recognised at 31 %")
    missed = dict(judged, recognised=False, **{"class": 7})
    assert take_text(missed).endswith("· not recognised (saw left)")


def test_hid_needs_its_button_and_a_bad_id_is_one_line(qtbot, tmp_path):
    page = _page(qtbot, tmp_path)
    form = page.form
    form.source.setCurrentIndex(form.source.findData("hid"))
    if not form.source.model().item(form.source.currentIndex()).isEnabled():
        pytest.skip("hidapi is not available here")
    assert "(required)" in form.hid_button.placeholderText()
    page.start()
    assert not page.model.running and "needs the HID button" in page.error.text()
    form.hid_button.setText("pedal")
    page.start()
    assert not page.model.running and "must look like VID:PID" in page.error.text()
    form.source.setCurrentIndex(form.source.findData("simulated"))
    assert "(optional)" in form.hid_button.placeholderText()
    page.close()


def test_replay_says_its_prompts_follow_the_replayed_takes(qtbot, tmp_path):
    page = _page(qtbot, tmp_path)
    form = page.form
    assert form.replay_hint.isHidden() and form.reps.isEnabled()
    form.source.setCurrentIndex(form.source.findData("replay"))
    assert not form.replay_hint.isHidden() and "follow the replayed takes" in form.replay_hint.text()
    assert not form.reps.isEnabled() and not form.seed.isEnabled()
    page.close()


def test_every_control_has_a_tooltip(qtbot, tmp_path):
    page = _page(qtbot, tmp_path)
    kinds = (QtWidgets.QAbstractButton, QtWidgets.QComboBox, QtWidgets.QLineEdit, QtWidgets.QAbstractSpinBox,
             QtWidgets.QAbstractItemView, QtWidgets.QProgressBar)
    inner = (QtWidgets.QComboBox, QtWidgets.QAbstractSpinBox, QtWidgets.QAbstractItemView)  # their own parts
    controls = [w for w in page.findChildren(QtWidgets.QWidget) if isinstance(w, kinds)
                and not any(isinstance(a, inner) for a in _ancestors(w, page))]
    missing = [f"{type(w).__name__} {getattr(w, 'text', lambda: '')()}" for w in controls if not w.toolTip()]
    assert controls and not missing, missing
    page.close()


def _ancestors(w, top):
    p = w.parentWidget()
    while p is not None and p is not top:
        yield p
        p = p.parentWidget()


def test_a_recogniser_folder_that_is_not_one_is_a_one_line_error(qtbot, tmp_path):
    page = _page(qtbot, tmp_path)
    page.form.run.setText(str(tmp_path))
    page.start()
    assert not page.model.running and str(tmp_path) in page.error.text() and "\n" not in page.error.text()
    page.close()
