"""The Import page over its session model: offscreen for the widgets, ``gl`` for the 3D preview."""

from __future__ import annotations

import numpy as np
import pytest
from PySide6 import QtCore, QtGui

from collector.mocap.import_display import RECORDED, state_of
from collector.mocap.import_session import ImportSession, kind_from_name
from collector.mocap.importer import ImportOptions
from collector.mocap.mapping import MAPPINGS_DIR
from tests.mocap.import_fixtures import REST, write_take
from touche.skeleton import JOINTS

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


def test_the_kind_comes_from_the_file_name():
    assert kind_from_name("walk_02.c3d") == "walk" and kind_from_name("Walking.c3d") == "walk"
    assert kind_from_name("BlockHigh.c3d") == "defence" and kind_from_name("s1-defense-left.c3d") == "defence"
    assert kind_from_name("parry_3.c3d") == "defence" and kind_from_name("dataset-1_slash_normal_001.bvh") == "attack"
    assert kind_from_name("attack12.c3d") == "attack" and kind_from_name("IDLE.c3d") == "idle"
    assert kind_from_name("block_then_attack.c3d") == "defence"  # the first kind named
    for name in ("PiG_Calibration-FlatFoot-Hole.c3d", "sidewalk.c3d", "Vicon.c3d", "002_07.bvh"):
        assert kind_from_name(name) is None
    s = ImportSession()
    s.add_files(["idle_01.c3d", "Vicon.c3d"], kind="attack")
    assert [t.kind for t in s.takes] == ["idle", "attack"]  # else the kind chosen on the page


def test_markers_sit_on_the_mapped_skeleton(tmp_path):
    """The fixture's markers are on its joints: moved into the clip's character space (the
    walker faces world +X and walks away from the origin), they must land on the mapped joints."""
    s = _session(tmp_path)
    s.run_all()
    labels = s.marker_labels()
    for frame in (0, 10, 30):
        s.set_frame(frame)
        points, states = s.markers_frame()
        joints = s.skeleton_frame()[0]
        for j, name in enumerate(JOINTS[1:], start=1):
            if name == "head_end" or f"Actor:J_{name}" == "Actor:J_spine":  # head_end: from the rest pose
                continue
            i = labels.index(f"Actor:J_{name}")
            assert states[i] == RECORDED
            assert np.linalg.norm(points[i] - joints[j]) < 0.01, (frame, name)
    s.set_frame(13)  # 0.433 s: inside the spine marker's gap (rows 40-45 at 100 Hz)
    points, states = s.markers_frame()
    spine = labels.index("Actor:J_spine")
    assert states[spine] == state_of("spline") and np.isfinite(points[spine]).all()
    assert s.display().methods() == ["spline"]
    assert s.gaps() == [pytest.approx((0.395, 0.455, "spline"))]  # seconds on the raw time axis
    assert s.fill_summaries()["Actor:J_spine"] == {"spline": 6} and s.fill_summaries()["Actor:J_head"] == {}


def test_remove_a_file_and_clear_the_mapping(tmp_path):
    c3d, mapping = write_take(tmp_path)
    other, _ = write_take(tmp_path / "b", name="idle.c3d", gaps=False)
    s = ImportSession(ImportOptions(fps=30.0))
    s.add_files([c3d, other])
    s.set_mapping(mapping)
    s.run_all()
    assert [s.status(i) for i in range(2)] == ["mapped", "mapped"] and not s.saved
    s.select(1)
    s.remove(0)
    assert [t.path.name for t in s.takes] == ["idle.c3d"] and s.current == 0 and s.status(0) == "mapped"
    assert s.result().take.path == other and s.display().raw.n_frames == 120
    s.remove(0)
    assert s.takes == [] and s.current is None and s.saved and s.report_text() == "No file."
    s.add_files([c3d])
    s.run_all()
    s.clear_mapping()
    assert s.options.mapping is None and s.status(0) == "not imported"
    s.run_all()
    assert s.status(0) == "cleaned" and s.n_frames() == 36 and s.skeleton_frame() is None


def test_a_mapping_that_does_not_fit_falls_back_to_cleaning_only(qtbot, tmp_path):
    from collector.mocap.mapping import load_mapping
    from collector.ui.import_page import ImportPage

    c3d, _ = write_take(tmp_path)
    s = ImportSession(ImportOptions(fps=30.0))
    s.add_files([c3d, c3d])
    s.set_mapping(MAPPINGS_DIR / "vicon_plug_in_gait.json")  # needs the subject's measurements
    s.takes[1].mapping = load_mapping(MAPPINGS_DIR / "cmu.json")  # a mapping for BVH files
    page = ImportPage(s, with_3d=False)
    qtbot.addWidget(page)
    import_all(qtbot, page)
    assert [s.status(i) for i in range(2)] == ["cleaned, not mapped"] * 2 and not s.has_clips()
    assert "cleaned, not mapped" in page.file_list.item(0).text()
    assert "e0b050" in page.message.styleSheet() and "does not fit" in page.message.text()  # amber, not red
    assert "Plug-in Gait joint centres" in s.mapping_problem(0) and "is for BVH" in s.mapping_problem(1)
    text = page.report.toPlainText()
    assert "the mapping does not fit" in text and "PROCESSING" in text and "filled spline 6" in text
    assert page.frame_slider.maximum() == 35 and "cleaned markers only" in page.frame_label.text()
    page.file_list.setCurrentRow(1)
    assert "is for BVH" in page.report.toPlainText() and s.trajectory() is not None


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
    assert (clip.kind, clip.direction) == ("attack", 4) and "attack ·" in page.file_list.item(0).text()
    # the gaps of the plotted marker, shaded by the method that filled them
    page.marker_box.setCurrentText("Actor:J_spine")
    assert page.bands.bands == [pytest.approx((0.395, 0.455, "spline"))] and "spline 1" in page.gap_label.text()
    assert page.bands.zValue() < page.after_curves[0].zValue()
    from collector.mocap.clean import FILL_METHODS
    from collector.ui.import_page import FILL_COLORS

    assert {*FILL_METHODS, "open"} == set(FILL_COLORS)  # every method has its colour
    assert not page.marker_box.itemIcon(page.marker_box.currentIndex()).isNull()
    assert "spline 6 fr" in page.marker_box.itemData(page.marker_box.currentIndex(), QtCore.Qt.ItemDataRole.ToolTipRole)
    assert page.plot.backgroundBrush().color().getRgb()[:3] == (24, 26, 32)  # as the other plots
    page.save_as(tmp_path / "saved.h5")
    assert "1 clips saved" in page.message.text() and page.message.styleSheet() == ""  # success: not red
    s.add_files([tmp_path / "walk.c3d"])
    assert page.file_list.count() == 2
    page.file_list.setCurrentRow(1)
    page.remove_button.click()
    assert page.file_list.count() == 1 and s.current == 0
    page.clear_mapping_button.click()
    assert s.options.mapping is None and "no mapping" in page.mapping_label.text()
    assert not page.clear_mapping_button.isEnabled() and "not imported" in page.file_list.item(0).text()


def test_removing_a_file_while_the_import_runs(qtbot, tmp_path):
    from collector.ui.import_page import ImportPage

    files = [write_take(tmp_path / f"t{k}", name=f"walk{k}.c3d")[0] for k in range(3)]
    s = ImportSession(ImportOptions(fps=30.0))
    s.add_files(files)
    page = ImportPage(s, with_3d=False)
    qtbot.addWidget(page)
    page.import_button.click()
    assert not page.clear_mapping_button.isEnabled() and not page.mapping_button.isEnabled()
    s.select(1)
    qtbot.keyClick(page.file_list, QtCore.Qt.Key.Key_Delete)  # walk1 goes, its result is dropped
    qtbot.waitUntil(lambda: not s.running, timeout=60_000)
    assert [t.path.name for t in s.takes] == ["walk0.c3d", "walk2.c3d"]
    assert [s.status(i) for i in range(2)] == ["cleaned", "cleaned"]
    assert s.result().take.path.name == "walk2.c3d" and s.display().raw.source.endswith("walk2.c3d")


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
    # the cleaned markers alone: frames of the cleaned take (30 fps), in the cleaned world
    assert page.frame_slider.isEnabled() and page.frame_slider.maximum() == 35
    assert "cleaned markers only" in page.frame_label.text()
    points, states = s.markers_frame()
    assert points.shape == (28, 3) and (states == RECORDED).all()
    assert not page.clear_mapping_button.isEnabled()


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
    scene = page.scene
    assert scene.layer_visible("character") and scene.layers["character"].filled["opponent"]
    assert scene.layer_visible("raw markers") and scene.layer_visible("selected marker")
    assert not scene.layer_visible("filled markers")  # frame 5: nothing is in a gap
    page.frame_slider.setValue(13)  # the spine marker's gap: drawn in the spline's colour
    assert scene.layer_visible("filled markers")
    assert "spline" in scene._legend.text() and "recorded" in scene._legend.text()

    def amber_pixels() -> int:
        img = scene.grab_image().convertToFormat(QtGui.QImage.Format.Format_RGB888)
        a = np.frombuffer(img.constBits(), np.uint8).reshape(img.height(), img.bytesPerLine())[:, : 3 * img.width()]
        a = a.reshape(img.height(), img.width(), 3).astype(int)
        return int((np.abs(a - np.array([255, 191, 64])).max(axis=-1) < 40).sum())

    scene.set_layer_visible("character", False)  # the markers alone: they are drawn
    assert amber_pixels() > 20
    scene.set_layer_visible("raw markers", False)
    assert amber_pixels() == 0
