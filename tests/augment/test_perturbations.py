"""Property tests of the spatial perturbations: height, scale, trajectory, orientation."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from augment import (
    apply_height,
    apply_orientation,
    apply_scale,
    apply_trajectory,
    height,
    orientation,
    scale,
    trajectory,
)
from augment.spatial import GRIP_DISTANCE_M, SHOULDER_BELOW_HEAD_M, grip_weight, mean_heading
from tests.augment.strategies import floats, snapshot, streams, trajectories, unchanged, vectors
from touche.data import labels_from_segments
from touche.geometry import rotation

FAST = settings(max_examples=40, deadline=None)
DEVICES = ("head", "left", "right")


def assert_valid_and_labels_kept(before, after):
    assert after.problems() == []
    for key in DEVICES:
        q = getattr(after, key)[:, 3:].astype(np.float64)
        assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-5)
    # spatial perturbations never re-time: same frames, same segments, same labels
    assert np.array_equal(after.t, before.t)
    assert np.array_equal(after.segments, before.segments)
    assert np.array_equal(after.label, before.label)
    assert np.array_equal(after.progress, before.progress)
    assert np.array_equal(after.button, before.button)
    assert np.array_equal(after.tracked, before.tracked)


def distances(s):
    p = [getattr(s, k)[:, :3].astype(np.float64) for k in DEVICES]
    return np.stack([np.linalg.norm(p[i] - p[j], axis=1) for i, j in ((0, 1), (0, 2), (1, 2))], axis=1)


# --- height -----------------------------------------------------------------------------
@FAST
@given(streams(), floats(-0.3, 0.3))
def test_height_moves_every_device_by_the_same_vertical_offset(s, dy):
    snap = snapshot(s)
    out = apply_height(s, dy)
    assert unchanged(s, snap)
    assert_valid_and_labels_kept(s, out)
    for key in DEVICES:
        d = getattr(out, key).astype(np.float64) - getattr(s, key).astype(np.float64)
        assert np.allclose(d[:, [0, 2]], 0.0, atol=1e-6)
        assert np.allclose(d[:, 1], dy, atol=2e-6)
        assert np.array_equal(getattr(out, key)[:, 3:], getattr(s, key)[:, 3:])
    assert np.isclose(out.height_m, s.height_m + dy)


@FAST
@given(streams(), st.integers(0, 2**32 - 1))
def test_height_draws_within_its_range_and_reports_it(s, seed):
    out, params = height(s, np.random.default_rng(seed), {"offset_m": [-0.05, 0.02]})
    assert -0.05 <= params["offset_m"] <= 0.02
    d = out.head[:, 1].astype(np.float64) - s.head[:, 1]
    assert np.allclose(d, params["offset_m"], atol=2e-6)


# --- scale ------------------------------------------------------------------------------
@FAST
@given(streams(), floats(0.7, 1.3))
def test_scale_keeps_the_grip_and_scales_reach(s, k):
    snap = snapshot(s)
    out = apply_scale(s, k)
    assert unchanged(s, snap)
    assert_valid_and_labels_kept(s, out)
    assert np.array_equal(out.head, s.head)
    for key in ("left", "right"):  # orientations untouched
        assert np.array_equal(getattr(out, key)[:, 3:], getattr(s, key)[:, 3:])
    lp, rp = s.left[:, :3].astype(np.float64), s.right[:, :3].astype(np.float64)
    w = grip_weight(lp, rp)
    gap_in = rp - lp
    gap_out = out.right[:, :3].astype(np.float64) - out.left[:, :3]
    anchor = s.head[:, :3].astype(np.float64) - [0.0, SHOULDER_BELOW_HEAD_M, 0.0]
    held = w == 1.0
    # hands on one hilt: the gap between them is exactly kept, the hilt's reach is scaled
    assert np.allclose(gap_out[held], gap_in[held], atol=1e-5)
    mid_in, mid_out = 0.5 * (lp + rp), 0.5 * (out.left[:, :3].astype(np.float64) + out.right[:, :3])
    assert np.allclose(mid_out - anchor, k * (mid_in - anchor), atol=1e-5)
    # hands apart: each hand's reach is scaled alone
    apart = w == 0.0
    for key, p in (("left", lp), ("right", rp)):
        assert np.allclose(getattr(out, key)[apart, :3] - anchor[apart], k * (p[apart] - anchor[apart]), atol=1e-5)


def test_grip_weight_is_one_together_and_zero_apart():
    left = np.zeros((3, 3))
    right = np.array([[0.1, 0, 0], [0.35, 0, 0], [0.6, 0, 0]])
    w = grip_weight(left, right)
    assert w[0] == 1.0 and 0.0 < w[1] < 1.0 and w[2] == 0.0
    assert GRIP_DISTANCE_M[0] < 0.35 < GRIP_DISTANCE_M[1]


@FAST
@given(streams())
def test_scale_one_is_the_identity(s):
    out = apply_scale(s, 1.0)
    for key in DEVICES:
        assert np.allclose(getattr(out, key), getattr(s, key), atol=1e-6)


# --- trajectory -------------------------------------------------------------------------
@FAST
@given(streams(), trajectories())
def test_trajectory_moves_both_hands_together(s, tr):
    snap = snapshot(s)
    out = apply_trajectory(s, **tr)
    assert unchanged(s, snap)
    assert_valid_and_labels_kept(s, out)
    assert np.array_equal(out.head, s.head)
    dl = out.left[:, :3].astype(np.float64) - s.left[:, :3]
    dr = out.right[:, :3].astype(np.float64) - s.right[:, :3]
    assert np.allclose(dl, dr, atol=1e-5)  # rigid: the grip keeps its shape
    for key in ("left", "right"):
        assert np.array_equal(getattr(out, key)[:, 3:], getattr(s, key)[:, 3:])
    bound = np.sum(np.abs(np.asarray(tr["amp_m"]).reshape(-1, 3)), axis=0) + 1e-5
    assert np.all(np.abs(dl) <= bound)


def test_trajectory_is_smooth_and_low_frequency():
    from augment.testing import random_stream

    s = random_stream(np.random.default_rng(1), 900, 5)
    out, params = trajectory(s, np.random.default_rng(2))
    d = out.right[:, :3].astype(np.float64) - s.right[:, :3]
    assert np.abs(d).max() > 1e-3  # it did something
    # the displacement's velocity stays small next to a strike's (metres per second)
    v = np.linalg.norm(np.diff(d, axis=0), axis=1) * s.fps
    assert v.max() < 0.5
    assert all(h <= 0.8 for h in params["hz"])


# --- orientation ------------------------------------------------------------------------
@FAST
@given(streams(), floats(-np.pi, np.pi), vectors(-0.3, 0.3))
def test_orientation_keeps_distances_and_the_grip(s, yaw, tilt):
    snap = snapshot(s)
    out = apply_orientation(s, yaw, tilt)
    assert unchanged(s, snap)
    assert_valid_and_labels_kept(s, out)
    assert np.allclose(distances(out), distances(s), atol=5e-5)
    # the relative orientation of the two controllers (the grip) is unchanged
    rel_in = (rotation(s.left).inv() * rotation(s.right)).as_matrix()
    rel_out = (rotation(out.left).inv() * rotation(out.right)).as_matrix()
    assert np.allclose(rel_in, rel_out, atol=5e-5)
    # heights are unchanged: the turn is about the vertical axis
    for key in DEVICES:
        assert np.allclose(getattr(out, key)[:, 1], getattr(s, key)[:, 1], atol=1e-5)


@FAST
@given(streams(), floats(-1.0, 1.0))
def test_orientation_turns_the_head_by_the_yaw_about_the_player(s, yaw):
    out = apply_orientation(s, yaw, (0.0, 0.0, 0.0))
    turned = (mean_heading(out) - mean_heading(s) - yaw + np.pi) % (2 * np.pi) - np.pi
    assert abs(turned) < 1e-4
    # the pivot is the head's mean horizontal position, which therefore stays put
    assert np.allclose(out.head[:, [0, 2]].astype(np.float64).mean(0), s.head[:, [0, 2]].astype(np.float64).mean(0), atol=1e-5)


@FAST
@given(streams(), st.integers(0, 2**32 - 1))
def test_drawn_spatial_parameters_reproduce_the_copy(s, seed):
    from augment.spatial import apply_orientation_deg

    for draw, apply in ((height, apply_height), (scale, apply_scale), (trajectory, apply_trajectory), (orientation, apply_orientation_deg)):
        out, params = draw(s, np.random.default_rng(seed))
        again = apply(s, **params)
        for key in DEVICES:
            assert np.array_equal(getattr(again, key), getattr(out, key))


def test_labels_still_follow_segments_after_every_perturbation():
    from augment.testing import random_stream

    s = random_stream(np.random.default_rng(5), 600, 12)
    for f in (height, scale, trajectory, orientation):
        out, _ = f(s, np.random.default_rng(0))
        label, progress = labels_from_segments(out.n_frames, out.segments)
        assert np.array_equal(label, out.label) and np.allclose(progress, out.progress)
