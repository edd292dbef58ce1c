"""``touche train all``: one run folder, both models, reports, resume from the last stage."""

from __future__ import annotations

import json

import pytest
from small_data import make_gestures, make_mocap

from studio.cli import main
from touche import ToucheError
from touche.runtime.recognizer import GestureRecognizer
from touche.runtime.synthesis import DefenceNetwork
from trainers.all.folder import RunFolder, list_runs
from trainers.all.run import train_all
from trainers.all.settings import Settings
from trainers.all.stages import STAGES
from trainers.progress import Cancelled


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("data")
    return make_gestures(root / "g.h5"), make_mocap(root / "m.h5", n_clips=5)


def _settings(data, **kw) -> Settings:
    g, m = data
    return Settings(gestures=str(g), mocap=str(m), **{"preset": "smoke", "augment": 1, "parallel": False, **kw})


@pytest.fixture(scope="module")
def smoke_run(data, tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "run"
    events: list[dict] = []
    summary = train_all(_settings(data), out, on_event=events.append)
    return out, summary, events


@pytest.mark.slow
def test_train_all_writes_both_bundles_reports_summary_and_report(smoke_run, data):
    out, summary, events = smoke_run
    for rel in ("summary.json", "report.html", "run.json", "data/gestures_x1.h5", "gesture/gesture.json",
                "gesture/gesture.safetensors", "gesture/gesture.onnx", "gesture/report.json", "gesture/plots/figure3.png",
                "defence/defence.json", "defence/defence.safetensors", "defence/defence.onnx", "defence/report.json",
                "defence/plots/pose_difference.png"):
        assert (out / rel).is_file(), rel
    assert [e["stage"] for e in events if e["type"] == "stage" and e["state"] == "started"] == list(STAGES)
    m = summary["metrics"]
    assert 0 <= m["gesture"]["mid_accuracy"] <= 1 and m["defence"]["pose_difference_mean"] > 0
    assert summary["paper"]["defence"]["mean"] == 0.427 and summary["paper"]["gesture"]["mid_accuracy"] == 0.80
    assert summary["data"]["gestures"]["sha256"] and summary["data"]["gestures_trained"]["path"].endswith("gestures_x1.h5")
    assert set(summary["stages"]) >= set(STAGES[:-1]) and all(v["seconds"] is not None for v in summary["stages"].values())
    html = (out / "report.html").read_text()
    assert "gesture/plots/figure3.png" in html and "defence/plots/pose_difference.png" in html and "0.427" in html
    assert summary["data"]["mocap"]["sha256"] in html
    # the runtime's loaders take the run folder itself (touche play --run RUN)
    assert GestureRecognizer.load(out).meta["model"] == "gesture-conv1d"
    assert DefenceNetwork.load(out).n_joints == 24
    (row,) = list_runs(out.parent)
    assert row["finished"] and row["mid_accuracy"] == m["gesture"]["mid_accuracy"]


@pytest.mark.slow
def test_the_same_command_again_skips_every_finished_stage(smoke_run, data):
    out, summary, _ = smoke_run
    log = (out / "gesture" / "log.jsonl").read_text()
    events: list[dict] = []
    again = train_all(_settings(data), out, on_event=events.append)
    started = [e for e in events if e["type"] == "stage" and e.get("state") == "started"]
    assert not started and all(e.get("skipped") for e in events if e["type"] == "stage")
    assert (out / "gesture" / "log.jsonl").read_text() == log and again["metrics"] == summary["metrics"]


@pytest.mark.slow
def test_a_cancelled_run_resumes_without_redoing_the_recogniser(data, tmp_path):
    out = tmp_path / "run"
    seen = []

    def check():  # cancel once the defence trainer has done a few steps
        if seen and seen[-1].get("stage") == "defence" and seen[-1].get("step", 0) >= 4:
            raise Cancelled

    with pytest.raises(Cancelled):
        train_all(_settings(data), out, on_event=seen.append, check=check)
    state = RunFolder(out).state()
    assert {"augment", "gesture", "evaluate_gesture", "export_gesture"} <= set(state["stages"])
    assert "defence" not in state["stages"]
    cut = json.loads((out / "defence" / "checkpoint.json").read_text())["step"]
    assert cut >= 4
    gesture_log = (out / "gesture" / "log.jsonl").read_text()
    events: list[dict] = []
    summary = train_all(_settings(data), out, on_event=events.append)
    started = [e["stage"] for e in events if e["type"] == "stage" and e.get("state") == "started"]
    assert started == ["defence", "evaluate_defence", "export_defence", "report"]
    first = next(e for e in events if e["type"] == "progress" and e["stage"] == "defence")
    assert first["resumed"] and first["step"] == cut
    assert (out / "gesture" / "log.jsonl").read_text() == gesture_log
    assert summary["metrics"]["defence"]["pose_difference_mean"] > 0


@pytest.mark.slow
def test_both_lanes_at_once_in_two_workers(data, tmp_path):
    out = tmp_path / "run"
    events: list[dict] = []
    summary = train_all(_settings(data, parallel=True, augment=0), out, on_event=events.append)
    plan = next(e for e in events if e["type"] == "plan")
    assert plan["parallel"]
    assert set(RunFolder(out).state()["stages"]) == set(STAGES)
    assert summary["augment"]["skipped"] == "--augment 0"
    assert {e["stage"] for e in events if e["type"] == "progress"} >= {"gesture", "defence"}


def test_refusals_are_one_line(data, tmp_path, capsys):
    g, m = data
    out = tmp_path / "run"
    RunFolder(out).save_state({"format": "touche-train-all", "settings": {**_settings(data).to_dict(), "preset": "quick"},
                               "inputs": {}, "stages": {}})
    with pytest.raises(ToucheError, match=r"other settings \(preset, gestures data, mocap data\).*--restart"):
        train_all(_settings(data), out)
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(ToucheError, match="not a train-all run"):
        train_all(_settings(data), other)
    assert (other / "notes.txt").read_text() == "mine"
    inside = out / "data" / "gestures_x1.h5"
    inside.parent.mkdir(parents=True)
    inside.write_bytes(g.read_bytes())
    with pytest.raises(ToucheError, match="is a file this run writes"):
        train_all(_settings((inside, m)), out)
    with pytest.raises(ToucheError, match="no such file"):
        Settings(gestures=str(tmp_path / "nope.h5"), mocap=str(m))
    rc = main(["train", "all", "--gestures", str(g), "--mocap", str(m), "--out", str(g), "--preset", "smoke"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.count("\n") == 0 and "is a file" in err


def test_a_job_cancel_of_any_class_becomes_the_trainers_cancel():
    from trainers.all.lanes import job_check

    class Foreign(Exception):  # the worker module's own Cancelled when it runs as __main__
        pass

    class Ctx:
        cancelled = False

        def check(self):
            if self.cancelled:
                raise Foreign

    ctx = Ctx()
    check = job_check(ctx)
    check()
    ctx.cancelled = True
    with pytest.raises(Cancelled):
        check()
