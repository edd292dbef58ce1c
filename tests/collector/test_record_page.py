"""The Record page records short simulated sessions (sampler and writer in their own processes)
under Xvfb, in the shell, with a recogniser run judging every take."""

from __future__ import annotations

import os

import h5py
import numpy as np
import pytest

from collector.session import SessionConfig, Subject
from tests.studio.helpers import studio_window
from touche.data import Dataset

pytestmark = pytest.mark.gl


def _ink(img, x0=0, y0=0, w=None, h=None) -> int:
    """Pixels that differ clearly from the dark background in a region of a QImage."""
    from PySide6.QtGui import QImage

    img = img.convertToFormat(QImage.Format.Format_RGB32)
    arr = np.frombuffer(img.constBits(), dtype=np.uint8, count=img.sizeInBytes())
    arr = arr.reshape(img.height(), img.bytesPerLine() // 4, 4)[:, : img.width(), :3].astype(int)
    arr = arr[y0 : y0 + (h or img.height()), x0 : x0 + (w or img.width())]
    return int(np.count_nonzero(arr.max(axis=2) > 110))


def screenshot(page):
    """The page with its 3D view rendered into the image."""
    from PySide6 import QtCore, QtGui

    img = page.grab().toImage()
    if page.scene is not None:
        p = QtGui.QPainter(img)
        at = page.scene.mapTo(page, QtCore.QPoint(0, 0))
        p.drawImage(QtCore.QRect(at, page.scene.size()), page.scene.grab_image())
        legend = page.scene._legend  # an overlay widget over the GL view
        p.drawPixmap(at + legend.pos(), legend.grab())
        p.end()
    return img


def test_record_page_shows_the_recognition_of_each_take_and_opens_the_file_in_label(qtbot, tmp_path,
                                                                                     recognizer_run):
    from PySide6.QtCore import Qt

    win = studio_window(qtbot, pages=("Record", "Label"), size=(1500, 900))
    page = win.show_page("Record")
    model = page.model
    out = tmp_path / "page.h5"
    model.config = SessionConfig(reps=1, classes=(2, 5, 7), countdown_s=0.5, gap_s=0.8)
    model.subject = Subject("s09", 1.8, "right")
    model.out_path, model.speed = out, 2.0
    model.recognizer = str(recognizer_run)
    page._refresh_form_from_model()
    assert page.form.source.currentData() == "simulated"
    for i in range(page.form.source.count()):  # unavailable backends are listed, disabled, with a reason
        item = page.form.source.model().item(i)
        assert item.isEnabled() or item.toolTip()
    page.form.notes.setFocus()
    qtbot.keyClick(page.form.notes, Qt.Key.Key_Return, Qt.KeyboardModifier.ControlModifier)  # the Start shortcut
    assert model.running, page.error.text()
    # the recogniser's frames arriving, then a strike in flight with the prompt shown
    qtbot.waitUntil(lambda: model._live is not None and model._live.count > 100, timeout=90_000)
    qtbot.waitUntil(lambda: model.status.state == "take" and model.status.frames > 150, timeout=90_000)
    img = screenshot(page)
    img.save(str(tmp_path / "record_page.png"))
    if os.environ.get("TOUCHE_SCREENSHOT"):
        img.save(os.environ["TOUCHE_SCREENSHOT"])
    assert page.prompt.label in (2, 5, 7) and page.prompt.active
    assert _ink(page.prompt.grab().toImage()) > 2000  # the big arrow and the class name
    assert _ink(page.scene.grab_image()) > 300  # head, hands, blade
    assert page.scene._legend.isVisible() and "right hand" in page.scene._legend.text()
    assert len(page.plots.curves["upper hand (m)"][0].getData()[0]) > 100
    assert len(page.plots.curves["model"][0].getData()[0]) > 50  # the recogniser's progress, live
    assert page.feedback.now.text().startswith("model: ")
    assert not page.form.notes.isEnabled()  # the form holds the session's settings while it runs
    qtbot.waitUntil(lambda: model.status.state == "finished", timeout=120_000)
    qtbot.waitUntil(lambda: not model.running and page.start_button.isEnabled(), timeout=10_000)
    assert page.state_label.text() == "Session complete (3/3 takes): saved"
    # every take judged, shown in the list and counted per class
    judged = [k for k in model.takes if "recognised" in k]
    assert len(judged) == len(model.takes) >= 3
    lines = [page.takes_list.item(i).text() for i in range(page.takes_list.count())]
    assert all("recognised" in line for line in lines), lines
    table = page.feedback.table
    per_class = {table.item(r, 0).text(): table.item(r, 1).text() for r in range(table.rowCount())}
    assert per_class["up-right"] == per_class["down"] == per_class["left"] == "1" and per_class["up"] == "0"
    # the file records which takes were recognised
    with Dataset.open(out) as ds:
        ds.check()
        (s,) = list(ds.streams())
    with h5py.File(out) as f:
        rows = f["streams"][s.name]["take_recognition"][()]
        assert str(recognizer_run.resolve()) in f["streams"][s.name].attrs["recognizer"]
    assert rows["start"].tolist() == s.segments["start"].tolist()
    assert rows["recognised"].tolist() == [int(k["recognised"]) for k in model.takes]
    # where it was saved, and Open in Label
    assert page.saved.isVisible() and str(out) in page.saved.text()
    assert page.form.out_path.text() != str(out) and not page.timer.isActive()
    page.open_label.click()
    assert win.current_name() == "Label" and win.current_page().document() == str(out)
