"""The Record page drives a short simulated session (sampler in its own process) under Xvfb."""

from __future__ import annotations

import os

import numpy as np
import pytest

from collector.record_model import RecordModel
from collector.session import SessionConfig, Subject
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


def test_record_page_runs_a_short_simulated_session(qtbot, tmp_path):
    from PySide6.QtCore import Qt

    from collector.ui.record_page import RecordPage

    out = tmp_path / "page.h5"
    model = RecordModel(config=SessionConfig(reps=1, classes=(2, 5, 7), countdown_s=0.5, gap_s=0.8),
                        subject=Subject("s09", 1.8, "right"), out_path=out, speed=2.0)
    page = RecordPage(model)
    qtbot.addWidget(page)
    page.resize(1400, 820)
    page.show()
    qtbot.waitExposed(page)
    assert page.source.currentData() == "simulated"
    for i in range(page.source.count()):  # unavailable backends are listed, disabled, with a reason
        item = page.source.model().item(i)
        assert item.isEnabled() or item.toolTip()
    page.refresh_usb()
    assert page.usb.text()
    page.activateWindow()
    qtbot.waitUntil(page.isActiveWindow, timeout=5000)
    page.out_path.setFocus()
    qtbot.keyClick(page.out_path, Qt.Key.Key_Return, Qt.KeyboardModifier.ControlModifier)  # the Start shortcut
    assert model.running, page.error.text()
    # wait for a strike in flight with the prompt shown, then take the screenshot
    qtbot.waitUntil(lambda: model.status.state == "take" and model.status.frames > 150, timeout=60_000)
    img = page.grab().toImage()
    img.save(str(tmp_path / "record_page.png"))
    if os.environ.get("TOUCHE_SCREENSHOT"):
        img.save(os.environ["TOUCHE_SCREENSHOT"])
    assert page.prompt.label in (2, 5, 7) and page.prompt.active
    prompt_img = page.prompt.grab().toImage()
    assert _ink(prompt_img) > 2000  # the big arrow and the class name
    assert _ink(page.scene.grab_image()) > 300  # head, hands, blade
    curves = page.plots.curves["upper hand (m)"]
    assert len(curves[0].getData()[0]) > 100
    assert "fps" in page.counters.text()
    qtbot.waitUntil(lambda: model.status.state == "finished", timeout=90_000)
    assert model.status.takes_done == 3
    assert "3/3" in page.counters.text()
    assert page.takes_list.count() >= 3
    # ready for the next session once the sampler process has gone (it exits just after "finished")
    qtbot.waitUntil(lambda: not model.running and page.start_button.isEnabled(), timeout=10_000)
    assert page.out_path.text() != str(out) and not page.timer.isActive()
    page.close()
    with Dataset.open(out) as ds:
        ds.check()
        (s,) = list(ds.streams())
    assert s.subject == "s09" and len(s.segments) >= 3
    assert not model.running
