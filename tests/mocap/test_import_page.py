"""The Import page over its session model: offscreen for the widgets, ``gl`` for the 3D preview."""

from __future__ import annotations

import numpy as np
import pytest

from collector.mocap.import_session import ImportSession
from collector.mocap.importer import ImportOptions
from tests.mocap.import_fixtures import REST, write_take

pytest.importorskip("collector.mocap.clean")


def _session(tmp_path) -> ImportSession:
    c3d, mapping = write_take(tmp_path)
    s = ImportSession(ImportOptions(fps=30.0))
    s.add_files([c3d], kind="walk")
    s.set_mapping(mapping)
    return s


def import_all(qtbot, page) -> None:
    """Click Import all and wait for the background job to bring every take in."""
    page.import_button.click()
    assert page.session.running
    qtbot.waitUntil(lambda: not page.session.running, timeout=60_000)


def test_session_model(tmp_path):
    s = _session(tmp_path)
    events: list[str] = []
    s.subscribe(events.append)
    assert s.status(0) == "not imported" and s.n_frames() == 0
    s.run_all()
    assert s.status(0) == "mapped" and "result" in events
    assert s.marker == "Actor:J_spine"  # the marker with the most missing samples
    (tb, before), (ta, after) = s.trajectory()
    assert before.shape == (120, 3) and after.shape == (36, 3)
    assert tb[-1] == pytest.approx(1.19) and ta[-1] == pytest.approx(35 / 30)
    assert np.isnan(before[40:46]).all() and np.isfinite(after).all()
    s.set_frame(1000)
    assert s.frame == 35 and events[-1] == "frame"
    pos, parents, sword, opp = s.skeleton_frame()
    assert pos.shape == (24, 3) and len(parents) == 24 and sword.shape == (2, 3) and opp.shape == (2, 3)
    assert "filled spline 6" in s.report_text()
    n = s.save(tmp_path / "out.h5")
    assert n == 1
    s.set_mapping(tmp_path / "missing.json")
    assert "no such mapping" in s.last_error and events[-1] == "error"


def test_page_widgets(qtbot, tmp_path):
    from collector.ui.import_page import ImportPage

    s = _session(tmp_path)
    page = ImportPage(s, with_3d=False)
    qtbot.addWidget(page)
    assert page.file_list.count() == 1 and "not imported" in page.file_list.item(0).text()
    assert not page.save_button.isEnabled()
    import_all(qtbot, page)
    assert "mapped" in page.file_list.item(0).text()
    assert page.save_button.isEnabled()
    assert "filled spline 6" in page.report.toPlainText()
    assert page.marker_box.count() == 28 and page.marker_box.currentText() == "Actor:J_spine"
    x, y = page.after_curves[1].getData()
    assert len(x) == 36 and np.isfinite(y).all()
    page.marker_box.setCurrentText("Actor:J_head")
    assert s.marker == "Actor:J_head"
    _, y = page.after_curves[1].getData()
    assert np.allclose(y, REST[6, 1], atol=2e-3)  # the head's height (Y up, metres)
    assert page.frame_slider.maximum() == 35
    page.frame_slider.setValue(10)
    assert s.frame == 10 and "frame 11 / 36" in page.frame_label.text()
    assert page.kind_box.currentText() == "walk"
    page.kind_box.setCurrentText("attack")
    page.direction_box.setCurrentIndex(4)
    clip = s.result().clip
    assert (clip.kind, clip.direction) == ("attack", 4) and "[attack]" in page.file_list.item(0).text()


def test_page_without_mapping_shows_the_cleaning_only(qtbot, tmp_path):
    from collector.ui.import_page import ImportPage

    c3d, _ = write_take(tmp_path)
    s = ImportSession()
    s.add_files([c3d, tmp_path / "nothing.c3d"])
    page = ImportPage(s, with_3d=False)
    qtbot.addWidget(page)
    import_all(qtbot, page)
    assert "cleaned" in page.file_list.item(0).text() and "error" in page.file_list.item(1).text()
    assert "nothing.c3d" in page.message.text() and "e07060" in page.message.styleSheet()  # errors in red
    assert not page.frame_slider.isEnabled() and "no mapped clip" in page.frame_label.text()


@pytest.mark.gl
def test_page_3d_preview(qtbot, tmp_path):
    from collector.ui.import_page import ImportPage

    s = _session(tmp_path)
    page = ImportPage(s, with_3d=True)
    qtbot.addWidget(page)
    page.resize(1200, 700)
    page.show()
    qtbot.waitExposed(page)
    import_all(qtbot, page)
    page.frame_slider.setValue(5)
    assert page.scene.layer_visible("character") and page.scene.layers["character"].filled["opponent"]
    img = page.scene.grab_image()
    assert img.width() > 0 and img.height() > 0
