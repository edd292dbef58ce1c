"""The Train page in the shell: Train on the smoke preset, live curves, the results card, cancel."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from PySide6 import QtWidgets
from small_data import make_gestures, make_mocap

from studio import pages as registry
from tests.studio.helpers import studio_window

pytestmark = [pytest.mark.qt_log_ignore("propagateSizeHints")]


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("data")
    return make_gestures(root / "g.h5"), make_mocap(root / "m.h5", n_clips=5)


def _page(qtbot, data, runs):
    win = studio_window(qtbot, page="Train", with_3d=False, pages=("Train",))
    page = win.pages["Train"]
    page.session.set_runs_folder(runs)
    g, m = data
    page._choose("gestures", str(g))
    page._choose("mocap", str(m))
    page.preset_box.setCurrentText("smoke")
    page.augment_box.setValue(1)
    return win, page


@pytest.mark.gl
@pytest.mark.slow
def test_train_on_the_smoke_preset_shows_curves_then_the_results_card(qtbot, data, tmp_path):
    win, page = _page(qtbot, data, tmp_path / "runs")
    assert "4 streams" in page.summaries["gestures"].text() and "5 clips (5 defence)" in page.summaries["mocap"].text()
    assert page.train_button.isEnabled() and not page.cancel_button.isEnabled()
    points_while_running = []
    page.session.subscribe(lambda ev: points_while_running.append(page.curve_points()) if page.session.running else None)
    page.train_button.click()
    assert page.session.running and page.cancel_button.isEnabled() and page.busy_reason()
    qtbot.waitUntil(lambda: page.results.summary is not None, timeout=240_000)
    assert page.tabs.currentWidget() is page.results
    assert max(p["gesture"] for p in points_while_running) > 0 and max(p["defence"] for p in points_while_running) > 0
    assert all(st.state in ("done", "skipped") for st in page.session.stages.values())
    assert page.results.table.item(0, 1).text() != "—" and page.results.table.item(3, 2).text() == "0.427"
    assert not page.results.images["figure3.png"].pixmap().isNull()
    assert page.runs_table.rowCount() == 1 and page.results.play.isEnabled()
    asked = []
    page.openRequested.disconnect()  # the shell has no Play page yet (another branch adds it)
    page.openRequested.connect(lambda name, path: asked.append((name, path)))
    page.results.play.click()
    assert asked == [("Play", str(page.session.run))]
    win.grab().save(str(tmp_path / "train_page_results.png"))


@pytest.mark.gl
@pytest.mark.slow
def test_cancel_stops_the_job_after_a_checkpoint_and_resume_goes_on_from_it(qtbot, data, tmp_path):
    _win, page = _page(qtbot, data, tmp_path / "runs")
    page.preset_box.setCurrentText("quick")  # long enough to be cancelled while it trains
    page.augment_box.setValue(0)
    page.train_button.click()

    def step(m):  # the session replaces its stages when a run's plan arrives
        st = page.session.stages.get(m)
        return st.step if st is not None and st.state == "running" else 0

    qtbot.waitUntil(lambda: step("gesture") >= 1 and step("defence") >= 1, timeout=180_000)
    page.cancel_button.click()
    qtbot.waitUntil(lambda: not page.session.running and not page.timer.isActive(), timeout=180_000)
    run = page.session.run
    assert page.session.state == "cancelled" and page.results.summary is None
    cut = {m: json.loads((run / m / "checkpoint.json").read_text())["step"] for m in ("gesture", "defence")}
    logged = {m: [r["step"] for r in map(json.loads, (run / m / "log.jsonl").read_text().splitlines())] for m in cut}
    assert all(cut[m] >= 1 and max(logged[m]) <= cut[m] for m in cut)  # checkpointed where it stopped
    assert "gesture" not in json.loads((run / "run.json").read_text())["stages"]
    assert page.resume_button.isEnabled() and page.train_button.isEnabled()
    seen = []
    page.session.subscribe(lambda ev: seen.append(step("defence")) if ev == "progress" else None)
    page.resume_button.click()
    assert page.session.run == run and page.session.running
    qtbot.waitUntil(lambda: any(s and s > cut["defence"] for s in seen), timeout=180_000)
    assert min(s for s in seen if s) >= cut["defence"]  # went on from the checkpoint, not from 0
    assert page.curve_points()["defence"] > 0  # the resumed run's curves start from its log
    page.cancel_button.click()
    qtbot.waitUntil(lambda: not page.session.running and not page.timer.isActive(), timeout=180_000)
    assert page.session.state == "cancelled"


def test_the_train_page_is_registered_and_its_module_never_imports_torch():
    assert "Train" in registry.page_names()
    code = ("import sys; import trainers.ui.train_page, trainers.all.session; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('torch', 'onnx')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_a_dataset_of_the_wrong_kind_is_a_one_line_error(qtbot, data, tmp_path):
    from trainers.all.session import TrainSession
    from trainers.ui.train_page import TrainPage

    errors: list[str] = []
    page = TrainPage(TrainSession(tmp_path / "runs"))
    qtbot.addWidget(page)
    page.errorRaised.connect(errors.append)
    g, _m = data
    page._choose("mocap", str(g))
    assert errors and "is a gestures dataset, not mocap" in errors[0] and "\n" not in errors[0]
    assert page.session.mocap is None and not page.train_button.isEnabled()
    assert isinstance(page.stage_table, QtWidgets.QTableWidget)
