"""Property tests of the speed warp: labels follow the warp, progress 0 -> 1, durations / k."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from augment import apply_speed, speed
from augment._common import section
from augment.speed import warp_segments
from augment.testing import random_segments, random_stream
from tests.augment.strategies import floats, snapshot, streams, unchanged, wobbles
from touche.data import GestureStream
from touche.data.schema import SEGMENT_DTYPE

FAST = settings(max_examples=40, deadline=None)


def assert_labels_true(before, after):
    assert after.problems() == []
    for key in ("head", "left", "right"):
        q = getattr(after, key)[:, 3:].astype(np.float64)
        assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-5)
    assert np.allclose(np.diff(after.t), 1.0 / after.fps)  # resampled at the stream's rate
    seg = after.segments
    # the same gestures, of the same classes, in the same order
    assert len(seg) == len(before.segments)
    for f in ("label", "prompted", "flags"):
        assert np.array_equal(seg[f], before.segments[f])
    inside = np.zeros(after.n_frames, dtype=bool)
    for s in seg:
        a, z = int(s["start"]), int(s["stop"])
        assert 0 <= a < z <= after.n_frames
        inside[a:z] = True
        p = after.progress[a:z]
        assert np.all(after.label[a:z] == s["label"])
        if z - a == 1:
            assert p[0] == 1.0
        else:
            assert p[0] == 0.0 and p[-1] == pytest.approx(1.0)
            assert np.all(np.diff(p) > 0)  # strictly rising
    assert np.all(after.label[~inside] == 0) and np.all(after.progress[~inside] == 0.0)
    assert np.all(seg["start"][1:] >= seg["stop"][:-1])


@FAST
@given(streams(), floats(0.5, 2.0), wobbles())
def test_speed_keeps_labels_true(s, k, wobble):
    snap = snapshot(s)
    out = apply_speed(s, k, wobble)
    assert unchanged(s, snap)
    assert_labels_true(s, out)


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 400), st.integers(0, 2**32 - 1), floats(0.5, 2.0))
def test_uniform_factor_divides_segment_durations(n, seed, k):
    """Gestures separated by at least one frame (as button presses are): L / k ± 1 frame."""
    rng = np.random.default_rng(seed)
    s = random_stream(rng, n, 0)
    m = int(rng.integers(0, max(1, n // 6) + 1))
    seg = random_segments(rng, n, 2 * m)[0::2]  # every other segment: gaps of at least one frame
    s = s.with_segments(seg)
    out = apply_speed(s, k)
    assert_labels_true(s, out)
    assert abs(out.n_frames - (n - 1) / k - 1) <= 1.0
    d_in = (seg["stop"] - seg["start"]).astype(float)
    d_out = (out.segments["stop"] - out.segments["start"]).astype(float)
    assert np.all(np.abs(d_out - d_in / k) <= 1.0 + 1e-9), (d_in, d_out, k)


@FAST
@given(streams(jitter=False))
def test_factor_one_is_the_identity(s):
    out = apply_speed(s, 1.0)
    assert out.n_frames == s.n_frames
    assert np.array_equal(out.segments, s.segments)
    assert np.array_equal(out.button, s.button) and np.array_equal(out.tracked, s.tracked)
    for key in ("head", "left", "right"):
        a, b = getattr(out, key).astype(np.float64), getattr(s, key).astype(np.float64)
        assert np.allclose(a[:, :3], b[:, :3], atol=1e-5)
        assert np.allclose(np.abs(np.sum(a[:, 3:] * b[:, 3:], axis=1)), 1.0, atol=1e-5)


def test_slower_playback_interpolates_between_frames():
    """At half speed, every other output frame lies half-way between two input frames."""
    s = random_stream(np.random.default_rng(3), 200, 4, jitter=False)
    out = apply_speed(s, 0.5)
    assert out.n_frames == 2 * (s.n_frames - 1) + 1
    mid = 0.5 * (s.right[:-1, :3].astype(np.float64) + s.right[1:, :3])
    assert np.allclose(out.right[1::2, :3], mid, atol=1e-5)
    assert np.allclose(out.right[0::2, :3], s.right[:, :3], atol=1e-5)


def test_wobble_is_not_one_factor():
    """The warp's local rate varies along the stream: gestures of equal length come out unequal."""
    n = 90 * 20
    seg = np.zeros(20, dtype=SEGMENT_DTYPE)
    seg["start"] = np.arange(20) * 90 + 20
    seg["stop"] = seg["start"] + 45
    seg["label"] = 1
    s = random_stream(np.random.default_rng(0), n, 0).with_segments(seg)
    out = apply_speed(s, 1.0, [(0.15, 0.3, 0.0)])
    d = out.segments["stop"] - out.segments["start"]
    assert d.max() - d.min() >= 8
    assert_labels_true(s, out)


def test_a_segment_the_warp_would_skip_keeps_a_frame():
    held = np.array([0, 2, 4, 6])  # frames 1, 3, 5 are skipped
    seg = np.zeros(3, dtype=SEGMENT_DTYPE)
    seg["start"], seg["stop"], seg["label"] = [1, 3, 5], [2, 4, 7], [1, 2, 3]
    out = warp_segments(seg, held)
    assert list(out["label"]) == [1, 2, 3]
    assert np.all(out["stop"] > out["start"]) and np.all(out["start"][1:] >= out["stop"][:-1])
    assert out["stop"][-1] <= 4


def test_too_few_frames_for_the_gestures_is_an_error():
    from touche import ToucheError

    seg = np.zeros(3, dtype=SEGMENT_DTYPE)
    seg["start"], seg["stop"], seg["label"] = [0, 1, 2], [1, 2, 3], [1, 1, 1]
    with pytest.raises(ToucheError, match="3 gestures"):
        warp_segments(seg, np.array([0, 2]))


@FAST
@given(streams(), st.integers(0, 2**32 - 1))
def test_drawn_speed_parameters_reproduce_the_copy(s, seed):
    out, params = speed(s, np.random.default_rng(seed))
    lo, hi = section("speed", None)["factor"]  # the defaults' range (0.625-1.667)
    assert lo <= params["factor"] <= hi and len(params["wobble"]) == 2
    again = apply_speed(s, **params)
    assert np.array_equal(again.right, out.right) and np.array_equal(again.segments, out.segments)


def test_booleans_are_held_through_the_warp():
    s = random_stream(np.random.default_rng(4), 300, 6)
    tracked = s.tracked.copy()
    tracked[100:110, 1] = False
    s = s.replace(tracked=tracked)
    out = apply_speed(s, 0.5)
    lost = np.flatnonzero(~out.tracked[:, 1])
    assert lost.min() == 200 and lost.max() == 219  # ten frames lost become twenty
    # the button still matches the segments (it did before)
    assert np.array_equal(out.button, out.label > 0)


def test_single_frame_stream_is_returned_unchanged():
    s = random_stream(np.random.default_rng(0), 1, 1)
    out = apply_speed(s, 1.3, [(0.1, 0.5, 0.0)])
    assert isinstance(out, GestureStream) and out.n_frames == 1
