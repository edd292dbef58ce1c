"""The numpy recogniser: streaming == batch, the 16-frame causal window, events, bundles."""

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tests.fuzz.seeds import gesture_tensors
from touche import ToucheError
from touche.data import CLASSES, GestureStream
from touche.features.gesture import N_FEATURES, FeatureNormalizer, FeatureSpec, stream_features
from touche.runtime.bundle import BundleError, save_model
from touche.runtime.kernels import HAVE_NUMBA
from touche.runtime.recognizer import (
    ConvNet,
    EventConfig,
    EventDetector,
    GestureRecognizer,
    StreamingConvNet,
    detect_events,
    softmax,
)

C = 12  # small channels keep the tests fast; the maths is the same for 100


def _tensors(seed=0, channels=C, dilations=(4, 1), kernel=4, progress=()):
    return gesture_tensors(seed, channels, dilations, kernel, progress, P)


P = 7  # the progress layers' channels, where the network has them


def _meta(dilations=(4, 1), mean=0.0, std=1.0, progress=()):
    norm = FeatureNormalizer(np.full(N_FEATURES, mean), np.full(N_FEATURES, std))
    arch = {"dilations": list(dilations), "channels": C, "kernel_size": 4}
    if progress:
        arch.update(progress_dilations=list(progress), progress_channels=P)
    return {
        "model": "gesture-conv1d",
        "architecture": arch,
        "classes": list(CLASSES),
        "features": FeatureSpec().to_dict(),
        "normalization": norm.to_dict(),
        "events": {"hold_frames": 1},
        "config": {},
    }


@pytest.mark.parametrize("compiled", [False, pytest.param(True, marks=pytest.mark.skipif(not HAVE_NUMBA, reason="numba is not installed"))])
@pytest.mark.parametrize(("dilations", "progress"), [((4, 1), ()), ((2, 2, 1), ()), ((1,), ()), ((4, 1), (8, 4, 1)), ((1,), (2,))])
def test_streaming_equals_batch_and_reset_restarts(compiled, dilations, progress, monkeypatch):
    monkeypatch.setattr(StreamingConvNet, "compiled", compiled)
    net = ConvNet.from_tensors(_tensors(dilations=dilations, progress=progress),
                               _meta(dilations=dilations, mean=0.3, std=2.0, progress=progress))
    assert len(net.stacks) == 1 + bool(progress)
    x = np.random.default_rng(1).normal(0, 1, (200, N_FEATURES))
    logits, prog = net.forward(x)
    st = StreamingConvNet(net, dtype=np.float64)  # the same maths exactly
    out = [st.step(x[i]) for i in range(len(x))]
    np.testing.assert_allclose(np.array([o[0] for o in out]), logits, atol=1e-10)
    np.testing.assert_allclose(np.array([o[1] for o in out]), prog, atol=1e-10)
    assert np.all((prog > 0) & (prog < 1))
    st.reset()
    np.testing.assert_allclose(st.step(x[0])[0], logits[0], atol=1e-12)
    fast = StreamingConvNet(net)  # the default, float32 like the torch model
    out = [fast.step(x[i]) for i in range(len(x))]
    np.testing.assert_allclose(np.array([o[0] for o in out]), logits, atol=1e-5)


def test_the_window_is_16_causal_frames():
    net = ConvNet.from_tensors(_tensors(), _meta())
    assert net.receptive_field == 16
    x = np.random.default_rng(2).normal(0, 1, (80, N_FEATURES))
    base, _ = net.forward(x)
    x2 = x.copy()
    x2[30] += 5.0
    moved = np.any(np.abs(net.forward(x2)[0] - base) > 1e-12, axis=1)
    assert not moved[:30].any()  # causal: the past does not see the future
    assert not moved[46:].any()  # 16 frames: frame 30 is out of the window from frame 46 on
    assert moved[30] and moved[45]


def test_the_progress_layers_see_further_back_than_the_class_layers():
    net = ConvNet.from_tensors(_tensors(progress=(8, 4, 1)), _meta(progress=(8, 4, 1)))
    assert net.receptive_field == 1 + 3 * 13  # the wider stack's
    x = np.random.default_rng(2).normal(0, 1, (120, N_FEATURES))
    logits, prog = net.forward(x)
    x2 = x.copy()
    x2[30] += 5.0
    logits2, prog2 = net.forward(x2)
    class_moved = np.any(np.abs(logits2 - logits) > 1e-12, axis=1)
    progress_moved = np.abs(prog2 - prog) > 1e-12
    assert class_moved[30] and class_moved[45] and not class_moved[46:].any()  # the class: 16 frames
    assert not progress_moved[:30].any() and progress_moved[69] and not progress_moved[70:].any()  # progress: 40


def test_layers_that_do_not_chain_are_refused():
    t = _tensors()
    t["convs.1.weight"] = t["convs.1.weight"][:, :5]
    with pytest.raises(ToucheError, match=r"convs\.1\.weight"):
        ConvNet.from_tensors(t, _meta())
    t = _tensors()
    del t["class_head.bias"]
    with pytest.raises(ToucheError, match=r"class_head\.bias"):
        ConvNet.from_tensors(t, _meta())


def test_a_bundle_whose_features_and_weights_disagree_on_the_rates_is_refused():
    meta = _meta()
    meta["features"] = FeatureSpec(rates=True).to_dict()  # 28 features claimed, weights and normalisation for 14
    with pytest.raises(ToucheError, match=r"convs\.0\.weight"):
        ConvNet.from_tensors(_tensors(), meta)
    t = _tensors()
    t["convs.0.weight"] = np.concatenate([t["convs.0.weight"]] * 2, axis=1)  # weights for 28
    with pytest.raises(ToucheError, match="mean"):
        ConvNet.from_tensors(t, meta)
    meta["normalization"] = FeatureNormalizer(np.zeros(28), np.ones(28)).to_dict()
    assert ConvNet.from_tensors(t, meta).n_features == 28  # all three agree
    meta["architecture"]["in_features"] = 14
    with pytest.raises(ToucheError, match="in_features"):
        ConvNet.from_tensors(t, meta)


def _feed(det, frames):
    out = []
    for lab, p in frames:
        out += det.update(lab, 1.0, p)
    return [(e.kind, e.label, e.frame, e.complete) for e in out]


def test_events_begin_under_half_and_end_over_half():
    det = EventDetector(EventConfig(hold_frames=1))
    frames = [(0, 0.0)] * 3 + [(3, 0.1 * i) for i in range(10)] + [(0, 0.0)] * 3
    assert _feed(det, frames) == [("begin", 3, 3, True), ("end", 3, 9, True)]


def test_events_debounce_lost_gestures_and_late_detections():
    det = EventDetector(EventConfig(hold_frames=2))
    frames = [(2, 0.1), (0, 0.0), (2, 0.1), (2, 0.2), (2, 0.3), (0, 0.0), (0, 0.0)]
    # a one-frame blip is ignored; the gesture is lost before 50 %: an incomplete end
    assert _feed(det, frames) == [("begin", 2, 3, True), ("end", 2, 6, False)]
    det.reset()
    # first seen already past 50 %: no begin and no end
    assert _feed(det, [(4, 0.7), (4, 0.8), (4, 0.9), (0, 0), (0, 0)]) == []
    det.reset()
    # first seen past 50 % by a progress that still reads the motion before the strike, which
    # then falls under 50 % while the class is held: it begins there, and ends past 50 %
    frames = [(6, 0.97), (6, 0.85), (6, 0.57), (6, 0.43), (6, 0.45), (6, 0.6), (0, 0), (0, 0)]
    assert _feed(det, frames) == [("begin", 6, 3, True), ("end", 6, 5, True)]
    det.reset()
    # another class takes over before the end: the first ends incomplete, the second begins
    frames = [(1, 0.1), (1, 0.2), (5, 0.25), (5, 0.3), (5, 0.6)]
    assert _feed(det, frames) == [("begin", 1, 1, True), ("end", 1, 3, False), ("begin", 5, 3, True), ("end", 5, 4, True)]


def test_a_strike_first_seen_before_the_split_begins_though_its_hold_ends_past_it():
    """The hold debounces; whether a class is a begin or merely seen is decided by the progress
    when its run began (fast real strikes pass the split within the hold)."""
    det = EventDetector(EventConfig(hold_frames=3))
    assert _feed(det, [(0, 0.0), (5, 0.4), (5, 0.46), (5, 0.53), (5, 0.6)]) == [("begin", 5, 3, True), ("end", 5, 4, True)]
    det.reset()
    assert _feed(det, [(0, 0.0), (5, 0.52), (5, 0.56), (5, 0.6), (5, 0.7)]) == []  # first seen past it: seen, no begin
    det.reset()  # a blip restarts the run, and its progress with it
    assert _feed(det, [(5, 0.3), (0, 0.0), (5, 0.55), (5, 0.6), (5, 0.65)]) == []


def test_the_swing_back_after_a_strike_does_not_begin_within_the_rebound():
    strike = [(3, 0.1 * i) for i in range(8)]  # right
    back = [(7, 0.1), (7, 0.2), (7, 0.3)]  # left, the opposite: the blade swinging back
    frames = strike + [(0, 0.0)] * 5 + back
    det = EventDetector(EventConfig(hold_frames=1, rebound_frames=10))
    assert _feed(det, frames) == [("begin", 3, 0, True), ("end", 3, 6, True)]
    det.reset()  # a swing back held on past the rebound's frames still does not begin
    assert _feed(det, strike + [(0, 0.0)] * 5 + [(7, 0.2)] * 20) == [("begin", 3, 0, True), ("end", 3, 6, True)]
    det = EventDetector(EventConfig(hold_frames=1, rebound_frames=4))  # lost at frame 8, back at 13: too late to be a rebound
    assert _feed(det, frames)[-1] == ("begin", 7, 13, True)
    det = EventDetector(EventConfig(hold_frames=1))  # no rebound: the paper's events
    assert _feed(det, frames)[-1] == ("begin", 7, 13, True)
    # another direction (not the same, not the opposite) begins at once
    det = EventDetector(EventConfig(hold_frames=1, rebound_frames=10))
    assert _feed(det, strike + [(0, 0.0)] * 5 + [(5, 0.1)])[-1] == ("begin", 5, 13, True)
    # nor does the same class again, and once it has passed, a real new strike begins
    det = EventDetector(EventConfig(hold_frames=1, rebound_frames=10))
    late = strike + [(0, 0.0)] * 2 + [(3, 0.1)] + [(0, 0.0)] * 15 + [(7, 0.1)]
    assert _feed(det, late) == [("begin", 3, 0, True), ("end", 3, 6, True), ("begin", 7, 26, True)]


def test_low_confidence_counts_as_none():
    det = EventDetector(EventConfig(hold_frames=1, min_confidence=0.6))
    assert det.update(3, 0.5, 0.1) == []
    assert [e.kind for e in det.update(3, 0.7, 0.1)] == ["begin"]


def _stream(n=300):
    t = np.arange(n) / 90.0
    head = np.column_stack([np.zeros(n), np.full(n, 1.65), np.zeros(n), Rotation.from_euler("y", (0.2 * np.sin(t))[:, None]).as_quat()])
    p = np.column_stack([0.3 * np.sin(4 * t), 1.2 + 0.3 * np.cos(3 * t), np.full(n, -0.4)])
    q = Rotation.from_rotvec(np.column_stack([np.sin(2 * t), 0.3 * t, np.zeros(n)])).as_quat()
    hand = np.column_stack([p, q])
    return GestureStream.from_segments("s", t, head, hand, hand, [(100, 150, 2)])


def test_recogniser_from_a_bundle_frame_by_frame_equals_the_whole_stream(tmp_path):
    stream = _stream()
    x = stream_features(stream, FeatureSpec())
    norm = FeatureNormalizer.fit([x])
    meta = {**_meta(), "normalization": norm.to_dict()}
    save_model(tmp_path, "gesture", _tensors(3), meta)
    rec = GestureRecognizer.load(tmp_path)
    assert rec.events.config.hold_frames == 1
    whole = rec.run(stream)
    probs, prog, events = [], [], []
    for i in range(stream.n_frames):
        r = rec.update(stream.head[i], stream.left[i], stream.right[i])
        probs.append(r.probs)
        prog.append(r.progress)
        events += r.events
    np.testing.assert_allclose(np.array(probs), whole["probs"], atol=1e-5)
    np.testing.assert_allclose(np.array(prog), whole["progress"], atol=1e-5)
    assert [(e.kind, e.label, e.frame) for e in events] == [(e.kind, e.label, e.frame) for e in whole["events"]]
    np.testing.assert_allclose(whole["probs"].sum(1), 1.0)


def test_bundles_of_another_model_are_refused(tmp_path):
    save_model(tmp_path, "gesture", _tensors(), {**_meta(), "model": "defence-pfnn"})
    with pytest.raises(BundleError, match="not a gesture recogniser"):
        GestureRecognizer.load(tmp_path)
    meta = json.loads((tmp_path / "gesture.json").read_text())
    meta.update(model="gesture-conv1d", classes=["none", "left"])
    (tmp_path / "gesture.json").write_text(json.dumps(meta))
    with pytest.raises(BundleError, match="classes"):
        GestureRecognizer.load(tmp_path)
    with pytest.raises(BundleError, match="no such run"):
        GestureRecognizer.load(tmp_path / "nope")


def test_detect_events_over_probabilities():
    probs = np.zeros((20, len(CLASSES)))
    probs[:, 0] = 1.0
    probs[5:15, 0], probs[5:15, 7] = 0.0, 1.0
    prog = np.r_[np.zeros(5), np.linspace(0, 1, 10), np.zeros(5)]
    ev = detect_events(softmax(np.log(probs + 1e-9)), prog, EventConfig(hold_frames=1))
    assert [(e.kind, e.name, e.frame) for e in ev] == [("begin", "left", 5), ("end", "left", 10)]


def test_an_incomplete_description_is_one_clear_error(tmp_path):
    meta = _meta()
    del meta["features"]
    save_model(tmp_path, "gesture", _tensors(), meta)
    with pytest.raises(BundleError, match="features must be a JSON object"):
        GestureRecognizer.load(tmp_path)
    t = _tensors()
    del t["convs.0.weight"]
    save_model(tmp_path, "gesture", t, _meta())
    with pytest.raises(BundleError, match=r"convs\.0\.weight"):
        GestureRecognizer.load(tmp_path)
