"""Training smoke test, resume, skipped segments, evaluation figures with known answers, CLI."""

import json

import numpy as np
import pytest
import torch

from studio.cli import main
from touche.data import CLASSES, Dataset, SegmentFlag
from touche.features.gesture import IGNORE, stream_features
from touche.runtime.recognizer import GestureEvent, GestureRecognizer
from trainers.gesture.config import GestureConfig, preset_config
from trainers.gesture.data import WindowSampler, class_weights, prepare_stream
from trainers.gesture.evaluate import HEADLINE, event_metrics, frame_metrics
from trainers.gesture.model import load_trained, predict
from trainers.gesture.toy import toy_stream
from trainers.gesture.train import train
from trainers.rundir import RunDir


@pytest.fixture(autouse=True)
def _one_thread():
    torch.set_num_threads(1)


@pytest.fixture(scope="module")
def toy_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("gestures") / "toy.h5"
    with Dataset.create(path, "gestures") as ds:
        for i in range(5):
            ds.write_stream(toy_stream(f"toy{i}", seed=i, n_gestures=6, flags={1: int(SegmentFlag.BAD)}))
    return path


def test_smoke_training_writes_a_bundle_and_resumes(toy_file, tmp_path):
    run = tmp_path / "run"
    cfg = preset_config("smoke", steps=4, tune_events=False)
    first = train(cfg, toy_file, run)
    assert first["steps"] == 4 and not first["resumed"]
    assert {"frame_accuracy", "mid_accuracy", "progress_mae"} <= set(first["val"])
    meta = json.loads((run / "gesture.json").read_text())
    assert meta["config"]["preset"] == "smoke" and meta["architecture"]["receptive_field"] == 16
    assert len(meta["normalization"]["mean"]) == 14
    assert RunDir(run).checkpoint_meta()["config"] == cfg.to_dict()
    log = RunDir(run).read_log()
    assert any("loss" in r for r in log) and any("val" in r for r in log)
    # running again with more steps resumes from the last checkpoint (step 4) and goes on
    ckpt_weights = (run / "checkpoint.safetensors").read_bytes()
    second = train(preset_config("smoke", steps=6, tune_events=False), toy_file, run)
    assert second["resumed"] and second["steps"] == 6
    assert (run / "checkpoint.safetensors").read_bytes() != ckpt_weights
    steps = [r["step"] for r in RunDir(run).read_log() if "loss" in r]
    assert steps == sorted(steps) and steps[-1] == 6
    # a finished run run again trains nothing and still reports where it stands
    third = train(preset_config("smoke", steps=6, tune_events=False), toy_file, run)
    assert third["steps"] == 6 and set(third["val"]) == set(first["val"])


def test_a_run_whose_progress_head_has_layers_of_its_own_loads_and_streams(toy_file, tmp_path):
    run = tmp_path / "run"
    cfg = preset_config("smoke", steps=3, tune_events=False, progress_dilations=[8, 1], progress_channels=8)
    train(cfg, toy_file, run)
    meta = json.loads((run / "gesture.json").read_text())
    arch = meta["architecture"]
    assert (arch["progress_dilations"], arch["progress_channels"], arch["receptive_field"]) == ([8, 1], 8, 1 + 3 * 9)
    rec = GestureRecognizer.load(run)
    assert rec.net.receptive_field == 28 and len(rec.net.stacks) == 2
    stream = toy_stream("other", seed=9, n_gestures=3)
    probs, prog = predict(load_trained(run), stream_features(stream, cfg.features))
    got = [rec.update(stream.head[i], stream.left[i], stream.right[i]) for i in range(stream.n_frames)]
    np.testing.assert_allclose([g.probs for g in got], probs, atol=1e-5)
    np.testing.assert_allclose([g.progress for g in got], prog, atol=1e-5)
    assert preset_config("quick").progress_dilations  # the preset the demo and the Train page use


def test_skipped_segments_are_neither_gesture_nor_none(toy_file):
    cfg = GestureConfig(window=64, batch_size=8)
    with Dataset.open(toy_file) as ds:
        stream = ds.read_stream("toy0")
    data = prepare_stream(stream, cfg)
    bad = stream.segments[1]
    assert np.all(data.y[bad["start"] : bad["stop"]] == IGNORE)
    assert np.all(data.y[stream.segments[0]["start"] : stream.segments[0]["stop"]] == stream.segments[0]["label"])
    w = class_weights([data], "inverse")
    assert w[0] < w[stream.segments[0]["label"]]  # the frequent "none" weighs less
    x, y, p, gesture = WindowSampler([data], cfg)(7)
    assert x.shape == (8, 64, 14) and y.shape == (8, 64) and 0 <= float(p.min()) <= float(p.max()) <= 1
    assert np.array_equal(gesture, y > 0)
    again = WindowSampler([data], cfg)(7)  # a step's batch is reproducible (resume)
    assert np.array_equal(again[0], x) and np.array_equal(again[1], y)


def _perfect(data, shift=0):
    probs = np.zeros((len(data.y), len(CLASSES)))
    probs[np.arange(len(data.y)), np.roll(np.maximum(data.y, 0), shift)] = 1.0
    return probs


def test_figures_of_perfect_and_of_wrong_predictions(toy_file):
    cfg = GestureConfig()
    with Dataset.open(toy_file) as ds:
        data = prepare_stream(ds.read_stream("toy2"), cfg)
    m = frame_metrics([(data, _perfect(data), data.p)])
    assert m["frame_accuracy"] == 1.0 and m["mid_accuracy"] == 1.0 and m["progress_mae"] == 0.0 and m["none_kept"] == 1.0
    assert m["accuracy_by_progress"]["accuracy"] == [1.0] * 10
    conf = np.array(m["confusion"]["matrix"])
    assert conf.trace() == conf.sum() == int((data.y >= 0).sum())
    wrong = np.zeros_like(_perfect(data))
    wrong[:, 0] = 1.0  # always "none"
    m = frame_metrics([(data, wrong, np.full(len(data.y), 0.5))])
    assert m["mid_accuracy"] == 0.0 and m["none_kept"] == 1.0
    assert m["frame_accuracy"] == pytest.approx(np.mean(data.y[data.y >= 0] == 0))
    never = np.zeros_like(wrong)
    never[:, 1] = 1.0  # always "up": no "none" kept
    assert frame_metrics([(data, never, data.p)])["none_kept"] == 0.0
    assert m["progress_envelopes"]["abs_error_95"][0] == pytest.approx(0.5, abs=0.06)


def test_event_matching(toy_file):
    cfg = GestureConfig()
    with Dataset.open(toy_file) as ds:
        data = prepare_stream(ds.read_stream("toy3"), cfg)
    seg = data.segments  # the BAD one (index 1 of the file) is not among them
    assert len(seg) == 5
    ev = []
    for k, s in enumerate(seg):
        if k == 4:
            continue  # a miss
        ev.append(GestureEvent("begin", int(s["label"]), int(s["start"]) + 9, 0.2, 1.0))  # 100 ms late
    ev.append(GestureEvent("begin", int(seg[0]["label"]), int(seg[0]["start"]) + 12, 0.3, 1.0))  # duplicate
    ev.append(GestureEvent("begin", 1 + int(seg[1]["label"]) % 8, int(seg[1]["start"]) + 3, 0.1, 1.0))  # wrong class
    ev.append(GestureEvent("begin", int(seg[2]["label"]), int(seg[2]["start"]) - 5, 0.1, 1.0))  # early: false
    ev.append(GestureEvent("end", int(seg[0]["label"]), int(seg[0]["stop"]) - 2, 0.8, 1.0))
    m = event_metrics([(data, ev)])
    assert (m["begins"], m["matched"], m["duplicates"], m["false"], m["false_early"]) == (7, 4, 1, 2, 1)
    assert m["precision"] == pytest.approx(4 / 7) and m["recall"] == pytest.approx(4 / 5)
    assert m["f1"] == pytest.approx(2 * (4 / 7) * (4 / 5) / (4 / 7 + 4 / 5))
    assert m["median_latency_ms"] == pytest.approx(100.0)
    assert m["false_per_minute"] == pytest.approx(2 / (len(data.y) / 90.0 / 60.0))
    assert m["before_half"] == 4 and m["recall_before_half"] == pytest.approx(4 / 5)  # 9 frames in: early in each
    late = [GestureEvent("begin", int(s["label"]), int(s["start"]) + int(0.7 * (s["stop"] - s["start"])), 0.4, 1.0) for s in seg]
    m = event_metrics([(data, late)])
    assert m["matched"] == 5 and m["before_half"] == 0 and m["recall_before_half"] == 0.0
    assert m["median_progress_at_begin"] == pytest.approx(0.7, abs=0.05)


def test_cli_train_evaluate_export(toy_file, tmp_path, capsys):
    run, report, plots = tmp_path / "run", tmp_path / "report.json", tmp_path / "plots"
    assert main(["train", "gesture", str(toy_file), "--out", str(run), "--preset", "smoke", "--steps", "3", "--no-progress"]) == 0
    assert (run / "gesture.onnx").is_file() and (run / "gesture.safetensors").is_file()
    held = tmp_path / "held.h5"
    with Dataset.create(held, "gestures") as ds:
        ds.write_stream(toy_stream("other", seed=77, n_gestures=4, height_m=1.6))
    code = main(["evaluate", "gesture", str(run), str(held), "--out", str(report), "--plots", str(plots), "--compare", f"again={run}"])
    assert code == 0
    r = json.loads(report.read_text())
    assert set(HEADLINE) <= set(r) and set(r) - set(HEADLINE) == {"data", "model", "compare", "by_stream"}
    assert set(r["events"]) >= {"precision", "recall", "f1", "median_latency_ms", "false_per_minute"}
    assert r["data"]["split"] == "all" and r["data"]["streams"] == ["other"]
    assert r["compare"]["again"]["mid_accuracy"] == r["mid_accuracy"]
    for name in ("figure3.png", "confusion.png", "training.png"):
        assert (plots / name).read_bytes()[:4] == b"\x89PNG"
    # on its own training file: the test split
    assert main(["evaluate", "gesture", str(run), str(toy_file), "--out", str(report)]) == 0
    assert json.loads(report.read_text())["data"]["split"] == "test"
    assert main(["export", "gesture", str(run)]) == 0
    capsys.readouterr()
    # bad input: one line, exit status 2
    (tmp_path / "junk.h5").write_text("not hdf5")
    assert main(["evaluate", "gesture", str(run), str(tmp_path / "junk.h5")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "junk.h5" in err[0]
    assert main(["evaluate", "gesture", str(tmp_path / "norun"), str(held)]) == 2
    assert "norun" in capsys.readouterr().err


def test_streams_marked_bad_by_a_curator_are_skipped(tmp_path):
    from trainers.gesture.data import load_split_streams

    path = tmp_path / "bad.h5"
    with Dataset.create(path, "gestures") as ds:
        for i in range(3):
            s = toy_stream(f"toy{i}", seed=i, n_gestures=4)
            ds.write_stream(s.replace(attrs={"flags": ["bad"]}) if i == 1 else s)
        ds.set_split("train", ["toy0", "toy1", "toy2"])
    loaded = load_split_streams(path, GestureConfig(window=64, batch_size=8))
    assert [s.name for s in loaded["train"]] == ["toy0", "toy2"]
