"""Gesture features: known answers, invariance, sign continuity, streaming == batch."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from touche import ToucheError
from touche.data import GestureStream, SegmentFlag
from touche.features.gesture import (
    IGNORE,
    N_FEATURES,
    RATE_NAMES,
    FeatureNormalizer,
    FeatureSpec,
    GestureFeatureStream,
    frame_targets,
    hand_features,
    kept_segments,
    stream_features,
)

SPEC = FeatureSpec(fps=90.0, head_time_constant_s=0.3)


def _poses(n=400, seed=0, head_turns=0.0):
    """Head wandering and turning (``head_turns`` full turns), hands swinging, random rotations."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 90.0
    head_p = np.column_stack([0.3 * np.sin(t), 1.65 + 0.02 * np.sin(3 * t), 0.2 * np.cos(t)])
    yaw = 0.3 * np.sin(0.7 * t) + 2 * np.pi * head_turns * t / t[-1]
    head_q = Rotation.from_euler("yx", np.column_stack([yaw, 0.1 * np.sin(2 * t)])).as_quat()
    hands = []
    for k in range(2):
        p = head_p + np.column_stack([0.2 * np.sin(2 * t + k), -0.4 + 0.2 * np.cos(3 * t), -0.4 + 0.05 * k * t])
        rv = np.cumsum(rng.normal(0, 0.05, (n, 3)), axis=0)
        hands.append(np.column_stack([p, Rotation.from_rotvec(rv).as_quat()]))
    return np.column_stack([head_p, head_q]), hands[0], hands[1]


def test_known_answer_hand_in_front_of_a_still_head():
    n = 5
    head = np.tile([0.5, 1.6, 2.0, 0, 0, 0, 1.0], (n, 1))
    left = np.tile([0.3, 1.2, 1.6, 0, 0, 0, 1.0], (n, 1))
    q = Rotation.from_euler("x", 0.4).as_quat()
    right = np.tile([0.7, 1.0, 1.5, *q], (n, 1))
    f = hand_features(head, left, right, SPEC)
    assert f.shape == (n, N_FEATURES)
    np.testing.assert_allclose(f[:, :7], np.tile([-0.2, -0.4, -0.4, 0, 0, 0, 1], (n, 1)), atol=1e-12)
    np.testing.assert_allclose(f[:, 7:10], np.tile([0.2, -0.6, -0.5], (n, 1)), atol=1e-12)
    np.testing.assert_allclose(f[:, 10:], np.tile(q, (n, 1)), atol=1e-12)


def test_facing_another_way_turns_the_hands_with_the_head():
    # head turned 90 degrees to the left (yaw +pi/2 faces -X): a hand at -X is straight ahead
    qh = Rotation.from_euler("y", np.pi / 2).as_quat()
    head = np.tile([0, 1.6, 0, *qh], (3, 1))
    hand = np.tile([-0.4, 1.2, 0, 0, 0, 0, 1.0], (3, 1))
    f = hand_features(head, hand, hand, SPEC)
    np.testing.assert_allclose(f[:, :3], np.tile([0, -0.4, -0.4], (3, 1)), atol=1e-12)


def test_features_do_not_depend_on_where_the_player_stands_or_faces():
    head, left, right = _poses(300)
    f0 = hand_features(head, left, right, SPEC)
    g = Rotation.from_euler("y", 2.1)
    shift = np.array([3.0, 0.0, -1.5])

    def move(pose):
        return np.column_stack([g.apply(pose[:, :3]) + shift, (g * Rotation.from_quat(pose[:, 3:])).as_quat()])

    f1 = hand_features(move(head), move(left), move(right), SPEC)
    np.testing.assert_allclose(f1[:, [0, 1, 2, 7, 8, 9]], f0[:, [0, 1, 2, 7, 8, 9]], atol=1e-9)
    # quaternions equal up to one sign per hand (the canonical first frame)
    for sl in (slice(3, 7), slice(10, 14)):
        np.testing.assert_allclose(np.abs(np.sum(f1[:, sl] * f0[:, sl], axis=1)), 1.0, atol=1e-9)


def test_quaternion_signs_are_continuous_and_start_with_positive_w():
    head, left, right = _poses(200, seed=3)
    flipped = right.copy()
    flipped[::3, 3:] *= -1  # the tracker may report either sign
    if flipped[0, 6] > 0:  # start on the negative-w side
        flipped[0, 3:] *= -1
    f = hand_features(head, left, flipped, SPEC)
    q = f[:, 10:]
    assert q[0, 3] >= 0
    assert np.all(np.sum(q[1:] * q[:-1], axis=1) > 0)
    np.testing.assert_allclose(f, hand_features(head, left, right, SPEC), atol=1e-9)


@pytest.mark.parametrize("turns", [0.0, 1.5])
def test_streaming_features_equal_the_batch(turns):
    head, left, right = _poses(500, seed=1, head_turns=turns)
    right[::7, 3:] *= -1
    batch = hand_features(head, left, right, SPEC)
    fs = GestureFeatureStream(SPEC)
    stream = np.array([fs.update(head[i], left[i], right[i]) for i in range(len(head))])
    np.testing.assert_allclose(stream, batch, atol=1e-9)
    fs.reset()
    np.testing.assert_allclose(fs.update(head[0], left[0], right[0]), batch[0], atol=1e-12)


@pytest.mark.parametrize("turns", [0.0, 1.5])
def test_rates_are_each_features_change_per_second_streaming_as_in_batch(turns):
    head, left, right = _poses(500, seed=2, head_turns=turns)
    right[::7, 3:] *= -1  # sign flips the features undo: the rates see no jump there
    spec = FeatureSpec(fps=90.0, head_time_constant_s=0.3, rates=True)
    assert spec.n_features == 2 * N_FEATURES and spec.names[N_FEATURES:] == RATE_NAMES
    s = GestureStream.from_segments("s", np.arange(500) / 90.0, head, left, right, [], fps=90.0)
    x = stream_features(s, spec)
    assert x.shape == (500, 28) and x.dtype == np.float32
    poses = hand_features(head, left, right, spec)
    np.testing.assert_allclose(x[:, :N_FEATURES], poses, atol=1e-6)  # the poses come first, as without rates
    np.testing.assert_allclose(x[0, N_FEATURES:], 0.0)  # nothing before the first frame
    np.testing.assert_allclose(x[1:, N_FEATURES:], np.diff(poses, axis=0) * 90.0, rtol=1e-5, atol=1e-4)
    assert np.abs(x[:, N_FEATURES:]).max() < 50  # no jump where a quaternion's sign was flipped
    fs = GestureFeatureStream(spec)
    stream = np.array([fs.update(head[i], left[i], right[i]) for i in range(len(head))])
    np.testing.assert_allclose(stream, x, rtol=1e-5, atol=1e-4)
    fs.reset()  # a fresh start: no rate from the last frame before the reset
    np.testing.assert_allclose(fs.update(head[7], left[7], right[7])[N_FEATURES:], 0.0)


def _stream(fps=90.0, flags=0):
    head, left, right = _poses(300)
    return GestureStream.from_segments(
        "s", np.arange(300) / fps, head, left, right, [(50, 100, 3, 3, 0), (150, 200, 5, 5, flags)], fps=fps
    )


def test_stream_features_check_the_rate():
    s = _stream()
    assert stream_features(s, SPEC).dtype == np.float32
    with pytest.raises(ToucheError, match="60 fps"):
        stream_features(_stream(fps=60.0), SPEC)


def test_targets_ignore_skipped_segments_but_keep_others():
    s = _stream(flags=int(SegmentFlag.BAD))
    y, p = frame_targets(s)
    assert np.all(y[50:100] == 3) and np.all(y[150:200] == IGNORE) and np.all(y[:50] == 0)
    np.testing.assert_allclose(p[50:100], np.linspace(0, 1, 50), atol=1e-6)
    assert len(kept_segments(s)) == 1
    y2, _ = frame_targets(_stream(flags=int(SegmentFlag.HESITATION)))
    assert np.all(y2[150:200] == 5)


def test_normalizer_round_trip_and_validation():
    x = np.random.default_rng(0).normal(3, 2, (1000, N_FEATURES))
    x[:, 5] = 1.0  # a constant feature gets the floor, not a division by zero
    norm = FeatureNormalizer.fit([x[:500], x[500:]])
    z = norm.apply(x)
    assert np.all(np.isfinite(z))
    np.testing.assert_allclose(z[:, :5].mean(0), 0, atol=1e-9)
    back = FeatureNormalizer.from_dict(norm.to_dict())
    np.testing.assert_allclose(back.apply(x), z)
    with pytest.raises(ToucheError):
        FeatureNormalizer.from_dict({"mean": [0.0] * 3, "std": [1.0] * 3})
    with pytest.raises(ToucheError):  # as many stds as means
        FeatureNormalizer.from_dict({"mean": [0.0] * 28, "std": [1.0] * 14})
    assert len(FeatureNormalizer.from_dict({"mean": [0.0] * 28, "std": [1.0] * 28}).mean) == 28  # with rates
    with pytest.raises(ToucheError):
        FeatureNormalizer.fit([np.zeros((0, N_FEATURES))])


def test_spec_round_trip_and_feature_names_guard():
    assert FeatureSpec.from_dict(SPEC.to_dict()) == SPEC
    d = SPEC.to_dict()
    d["names"] = d["names"][::-1]
    with pytest.raises(ToucheError, match="features"):
        FeatureSpec.from_dict(d)
    rates = FeatureSpec(rates=True)
    assert FeatureSpec.from_dict(rates.to_dict()) == rates
    old = SPEC.to_dict()
    del old["rates"]  # a bundle written before the rates: the 14 poses
    assert FeatureSpec.from_dict(old) == SPEC
    with pytest.raises(ToucheError, match="differ"):  # rates claimed, the 14 names listed
        FeatureSpec.from_dict({**SPEC.to_dict(), "rates": True})
    with pytest.raises(ToucheError, match="rates must be true or false"):
        FeatureSpec.from_dict({**SPEC.to_dict(), "rates": "yes"})
