"""Tampered model bundles: every architecture number is checked against the tensors
before anything is allocated, and a NaN model never loads, so nothing (``evaluate``, the
compiled streaming path) can run one."""

from __future__ import annotations

import json
import subprocess
import sys
import tracemalloc
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
from safetensors.numpy import load_file, save_file

from tests.data.helpers import make_stream
from tests.fuzz.seeds import defence_bundle, gesture_bundle
from touche.data import Dataset
from touche.runtime.bundle import BundleError
from touche.runtime.recognizer import GestureRecognizer
from touche.runtime.synthesis import DefenceNetwork

ROOT = Path(__file__).resolve().parents[2]


def _tamper(run: Path, name: str, meta=None, tensors=None) -> Path:
    if meta is not None:
        d = json.loads((run / f"{name}.json").read_text())
        meta(d)
        (run / f"{name}.json").write_text(json.dumps(d))
    if tensors is not None:
        t = load_file(str(run / f"{name}.safetensors"))
        tensors(t)
        save_file(t, str(run / f"{name}.safetensors"))
    return run


def _set(path, value):
    def edit(d):
        *keys, last = path
        for k in keys:
            d = d[k]
        d[last] = value
    return edit


def _poke(key, value, index=0):
    def edit(t):
        a = t[key].copy()
        a.reshape(-1)[index] = value
        t[key] = a
    return edit


GESTURE = {
    "NaN weight": ({"tensors": _poke("convs.1.weight", np.nan)}, "'convs.1.weight' holds NaN"),
    "infinite head": ({"tensors": _poke("class_head.bias", np.inf)}, "'class_head.bias' holds NaN or infinite"),
    "huge weight": ({"tensors": _poke("convs.0.bias", 1e6)}, "beyond ±10000"),
    "integer tensor": ({"tensors": lambda t: t.__setitem__("convs.0.bias", t["convs.0.bias"].astype(np.int32))}, "dtype int32"),
    "NaN normalisation": ({"meta": _set(("normalization", "mean"), [float("nan")] * 14)}, "mean must be a list of 14 finite"),
    "zero std": ({"meta": _set(("normalization", "std"), [0.0] * 14)}, "std must be a list of 14 numbers of at least"),
    "one dilation for two layers": ({"meta": _set(("architecture", "dilations"), [2])}, "2 convolution layers but dilations lists 1"),
    "progress layers without channels": ({"meta": _set(("architecture", "progress_dilations"), [2])},
                                         "progress_channels must be an integer in 1..4,096, not None"),
    "progress layers the weights lack": ({"meta": lambda d: d["architecture"].update(progress_dilations=[2], progress_channels=6)},
                                         "0 progress convolution layers but progress_dilations lists 1"),
    "progress weights the description lacks": ({"tensors": lambda t: t.__setitem__("pconvs.0.weight", t["convs.0.weight"])},
                                               "1 progress convolution layers but progress_dilations lists 0"),
    "progress dilations of a string": ({"meta": _set(("architecture", "progress_dilations"), "8,1")},
                                       "progress_dilations must be a list of 0..64 integers"),
    "a dilation of 10^9": ({"meta": _set(("architecture", "dilations"), [10**9, 1])}, "dilation must be an integer in 1..4,096"),
    "channels": ({"meta": _set(("architecture", "channels"), 7)}, "'convs.0.weight' has shape (6, 14, 3), the description says (7, 14, 3)"),
    "kernel size": ({"meta": _set(("architecture", "kernel_size"), 4)}, "the description says (6, 14, 4)"),
    "a string kernel size": ({"meta": _set(("architecture", "kernel_size"), "3")}, "kernel_size must be an integer"),
    "event split": ({"meta": _set(("events", "split"), 7.0)}, "split must be a number in 0..1"),
    "negative rebound": ({"meta": _set(("events", "rebound_frames"), -3)}, "rebound_frames must be an integer in 0..10,000"),
    "feature rate": ({"meta": _set(("features", "fps"), 1e-300)}, "fps must be a number in 1..10000"),
    "feature names": ({"meta": _set(("features", "names"), 3.0)}, "features names must be a list"),  # found by the fuzzer
}


@pytest.mark.parametrize("case", list(GESTURE))
def test_tampered_gesture_bundles_are_refused(tmp_path, case):
    edits, pattern = GESTURE[case]
    run = _tamper(gesture_bundle(tmp_path), "gesture", **edits)
    tracemalloc.start()
    try:
        with pytest.raises(BundleError) as e:
            GestureRecognizer.load(run)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert pattern in str(e.value) and "gesture" in str(e.value) and "\n" not in str(e.value), str(e.value)
    assert peak < 50 << 20  # refused before anything was sized from the description


def test_the_streaming_network_size_is_bounded(tmp_path, monkeypatch):
    run = gesture_bundle(tmp_path)
    monkeypatch.setenv("TOUCHE_MAX_STREAMING_WEIGHTS", "100")
    with pytest.raises(BundleError, match=r"streaming network would hold \d+ weights \(set TOUCHE_MAX_STREAMING_WEIGHTS"):
        GestureRecognizer.load(run)
    monkeypatch.setenv("TOUCHE_MAX_JSON_BYTES", "100")
    with pytest.raises(BundleError, match=r"gesture.json: is \d[\d,]* bytes \(set TOUCHE_MAX_JSON_BYTES"):
        GestureRecognizer.load(run)


DEFENCE = {
    "NaN weight": ({"tensors": _poke("W1", np.nan, 5)}, "'W1' holds NaN"),
    "NaN normalisation": ({"tensors": _poke("x_mean", np.nan)}, "'x_mean' holds NaN"),
    "zero std": ({"tensors": lambda t: t.__setitem__("y_std", np.zeros_like(t["y_std"]))}, "'y_std' must be at least"),
    "grid shape": ({"meta": _set(("grid", "shape"), [3, 2, 1])}, "'W0' has shape (4, 261, 8), the description says (6, 261, 8)"),
    "a grid of 10^9": ({"meta": _set(("grid", "shape"), [1000, 1000, 1000])}, "a grid of 1,000,000,000 points"),
    "more layers": ({"meta": _set(("n_layers",), 3)}, "'W2' must be (grid points"),
    "fewer layers": ({"meta": _set(("n_layers",), 1)}, "the description says (4, 261, 222)"),
    "an extra layer": ({"tensors": lambda t: t.__setitem__("W2", np.ones((4, 222, 3), np.float32))}, "more layers than n_layers = 2"),
    "joints": ({"meta": _set(("n_joints",), 25)}, "n_outputs 222 is not 231 for 25 joints"),
    "negative region": ({"meta": _set(("grid", "size"), [1.2, -2.0, 0.7])}, "size must be a list of 3 numbers of at least"),
    "an empty envelope": ({"tensors": lambda t: t.__setitem__("y_lo", t["y_hi"] + 1)}, "envelope y_lo..y_hi is empty"),
    "skeleton": ({"meta": _set(("skeleton", "parents"), [-1] * 24)}, "skeleton is not a valid skeleton"),
}


@pytest.mark.parametrize("case", list(DEFENCE))
def test_tampered_defence_bundles_are_refused(tmp_path, case):
    edits, pattern = DEFENCE[case]
    run = _tamper(defence_bundle(tmp_path), "defence", **edits)
    with pytest.raises(BundleError) as e:
        DefenceNetwork.load(run)
    assert pattern in str(e.value) and "defence" in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_the_valid_seeds_load_and_run(tmp_path):
    rec = GestureRecognizer.load(gesture_bundle(tmp_path))
    pose = np.array([0.0, 1.7, 0.0, 0.0, 0.0, 0.0, 1.0])
    assert np.isclose(rec.update(pose, pose, pose).probs.sum(), 1.0)
    assert DefenceNetwork.load(defence_bundle(tmp_path)).n_grid == 4


def test_every_event_setting_of_the_bundle_reaches_the_recogniser(tmp_path):
    """What training tuned (debounce, confidence, rebound) is what the runtime detects with."""
    events = {"split": 0.4, "min_confidence": 0.7, "hold_frames": 5, "rebound_frames": 30}
    run = _tamper(gesture_bundle(tmp_path), "gesture", meta=_set(("events",), events))
    assert asdict(GestureRecognizer.load(run).events.config) == events


def test_evaluate_refuses_a_nan_model_in_one_line(tmp_path):
    run = _tamper(gesture_bundle(tmp_path), "gesture", tensors=_poke("convs.0.weight", np.nan))
    data = tmp_path / "data.h5"
    with Dataset.create(data, "gestures") as ds:
        ds.write_stream(make_stream())
    r = subprocess.run([sys.executable, "-m", "studio", "evaluate", "gesture", str(run), str(data), "--out",
                        str(tmp_path / "report.json")], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 2 and "holds NaN" in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not (tmp_path / "report.json").exists()
