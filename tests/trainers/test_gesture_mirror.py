"""Left-handed players by mirroring: a mirrored recording is a strike of the mirrored class.

The mirror of a recording (``touche.features.gesture.mirror_stream``) and the mirror of its
features (``mirror_features``, what the trainer applies to a share of its windows) must agree,
and the classes must mirror with them. The trained recogniser on mirrored players is checked in
``test_gesture_quality.py`` (slow: it needs a trained model).
"""

import numpy as np
import pytest

from touche import ToucheError
from touche.data import CLASSES
from touche.data.schema import CLASS_DIRECTIONS
from touche.features.gesture import MIRRORED_CLASS, FeatureSpec, mirror_features, mirror_stream, stream_features
from trainers.gesture.config import GestureConfig
from trainers.gesture.data import frame_weights, training_batch

sample = pytest.importorskip("collector.sample")


@pytest.fixture(scope="module")
def player():
    return sample.generate_stream("vp", subject="vp", height_m=1.7, handedness="left", reps=1, seed=5)


def test_the_mirrored_classes():
    names = {CLASSES[c]: CLASSES[m] for c, m in enumerate(MIRRORED_CLASS)}
    assert names == {"none": "none", "up": "up", "down": "down", "right": "left", "left": "right",
                     "up_right": "up_left", "up_left": "up_right", "down_right": "down_left", "down_left": "down_right"}
    for c, (dx, dy) in CLASS_DIRECTIONS.items():
        assert CLASS_DIRECTIONS[int(MIRRORED_CLASS[c])] == pytest.approx((-dx, dy))


@pytest.mark.parametrize("rates", [False, True])
def test_the_features_of_a_mirrored_recording_are_the_mirrored_features(player, rates):
    spec = FeatureSpec(rates=rates)
    mirrored = mirror_stream(player)
    assert mirrored.handedness == "right"
    assert np.array_equal(mirrored.label, MIRRORED_CLASS[player.label])
    assert np.array_equal(mirrored.segments["label"], MIRRORED_CLASS[player.segments["label"]])
    np.testing.assert_allclose(stream_features(mirrored, spec), mirror_features(stream_features(player, spec)), atol=2e-5)
    # the hands really swap and move: not a no-op
    assert np.abs(stream_features(mirrored, spec) - stream_features(player, spec)).max() > 0.3


def test_mirroring_twice_gives_the_recording_back(player):
    twice = mirror_stream(mirror_stream(player))
    for key in ("head", "left", "right", "label", "progress", "tracked"):
        assert np.array_equal(getattr(twice, key), getattr(player, key)), key
    assert twice.handedness == player.handedness
    x = stream_features(player, FeatureSpec())
    assert np.array_equal(mirror_features(mirror_features(x)), x)
    x = stream_features(player, FeatureSpec(rates=True))
    assert np.array_equal(mirror_features(mirror_features(x)), x)
    assert mirror_features(x[:0, None]).shape == (0, 1, 28)  # a batch with no window mirrored


def test_a_mirrored_rotation_turns_the_other_way():
    from scipy.spatial.transform import Rotation

    x = np.zeros((1, 14))
    yaw = Rotation.from_euler("y", 0.4)  # turned towards the left
    x[0, 3:7] = yaw.as_quat()
    x[0, 10:14] = Rotation.from_euler("x", 0.3).as_quat()
    m = mirror_features(x)
    np.testing.assert_allclose(Rotation.from_quat(m[0, 10:14]).as_rotvec(), [0.0, -0.4, 0.0], atol=1e-12)  # left hand -> right
    np.testing.assert_allclose(Rotation.from_quat(m[0, 3:7]).as_rotvec(), [0.3, 0.0, 0.0], atol=1e-12)  # a pitch stays


def _batch(seed=0):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(8, 40, 14)).astype(np.float32)
    y = np.zeros((8, 40), dtype=np.int64)
    p = np.zeros((8, 40), dtype=np.float32)
    y[:, 20:30] = np.arange(1, 9)[:, None]
    p[:, 20:30] = np.linspace(0, 1, 10)
    y[:, :3] = -1
    return x, y, p, y > 0


def test_training_batches_mirror_a_share_of_windows_with_their_classes():
    cfg = GestureConfig(mirror=0.5, seed=3)
    x, y, p, g = _batch()
    xm, ym, *_ = training_batch((x.copy(), y.copy(), p, g), 7, cfg)
    flipped = np.array([not np.array_equal(a, b) for a, b in zip(xm, x)])
    assert 0 < flipped.sum() < len(x)
    np.testing.assert_array_equal(xm[flipped], mirror_features(x[flipped]))
    np.testing.assert_array_equal(ym[flipped], np.where(y[flipped] > 0, MIRRORED_CLASS[np.maximum(y[flipped], 0)], y[flipped]))
    np.testing.assert_array_equal(ym[~flipped], y[~flipped])
    assert (ym == -1).sum() == (y == -1).sum()
    again = training_batch((x.copy(), y.copy(), p, g), 7, cfg)
    assert np.array_equal(again[0], xm)  # the same step gives the same batch (resume repeats it)
    shard = training_batch((x[4:].copy(), y[4:].copy(), p[4:], g[4:]), 7, GestureConfig(mirror=0.5, seed=3, batch_size=8),
                           rows=np.arange(4, 8))
    np.testing.assert_array_equal(shard[0], xm[4:])  # one rank's rows mirror as in the whole batch
    np.testing.assert_array_equal(shard[1], ym[4:])
    none = training_batch((x.copy(), y.copy(), p, g), 7, GestureConfig(mirror=0.0, early_weight=0.0, guard_weight=0.0))
    assert np.array_equal(none[0], x) and np.array_equal(none[1], y) and np.all(none[4] == 1.0)


def test_training_batches_drop_the_orientation_of_a_share_of_windows():
    """``orientation_dropout``: those windows' quaternions (and rates) read 0, their positions,
    classes and progress stay; the same step drops the same windows, in a shard as in the batch."""
    from trainers.gesture.data import orientation_columns

    assert orientation_columns(14).tolist() == [3, 4, 5, 6, 10, 11, 12, 13]
    assert orientation_columns(28).tolist() == [3, 4, 5, 6, 10, 11, 12, 13, 17, 18, 19, 20, 24, 25, 26, 27]
    x, y, p, g = _batch()
    x = np.concatenate([x, x], axis=2)  # features with their rates
    q = orientation_columns(28)
    keep = np.setdiff1d(np.arange(28), q)
    cfg = GestureConfig(mirror=0.0, orientation_dropout=0.5, seed=3)
    xd, yd, pd, *_ = training_batch((x.copy(), y.copy(), p, g), 7, cfg)
    dropped = np.array([np.all(w[:, q] == 0.0) for w in xd])
    assert 0 < dropped.sum() < len(x)
    np.testing.assert_array_equal(xd[~dropped], x[~dropped])
    np.testing.assert_array_equal(xd[:, :, keep], x[:, :, keep])
    np.testing.assert_array_equal(yd, y)
    np.testing.assert_array_equal(pd, p)
    assert np.array_equal(training_batch((x.copy(), y.copy(), p, g), 7, cfg)[0], xd)
    shard = training_batch((x[4:].copy(), y[4:].copy(), p[4:], g[4:]), 7,
                           GestureConfig(mirror=0.0, orientation_dropout=0.5, seed=3, batch_size=8), rows=np.arange(4, 8))
    np.testing.assert_array_equal(shard[0], xd[4:])
    every = training_batch((x.copy(), y.copy(), p, g), 7, GestureConfig(mirror=0.0, orientation_dropout=1.0))[0]
    assert np.all(every[:, :, q] == 0.0) and np.array_equal(every[:, :, keep], x[:, :, keep])
    with pytest.raises(ToucheError, match="orientation_dropout"):
        GestureConfig(orientation_dropout=1.5)


def test_frame_weights_reward_early_frames_and_guard_the_strike():
    cfg = GestureConfig(early_weight=2.0, early_span=0.5, guard_s=3 / 90, guard_weight=4.0)
    _, y, p, _ = _batch()
    w = frame_weights(y, p, cfg)
    row = w[0]
    assert row[20] == pytest.approx(3.0)  # onset: 1 + early_weight
    assert row[22] == pytest.approx(1.0 + 2.0 * (1.0 - (2 / 9) / 0.5))
    assert np.all(row[25:30] == 1.0)  # past half of the strike
    assert np.all(row[17:20] == 5.0) and row[16] == 1.0  # the three "none" frames before the onset ...
    assert np.all(row[30:33] == 5.0) and row[33] == 1.0  # ... and after the end
    assert np.all(row[34:] == 1.0) and np.all(row[:16] == 1.0)
    assert np.all(row[:3] == 1.0)  # IGNORE frames are no "none" frames
