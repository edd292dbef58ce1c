"""The defence model's features: the paper's five groups, with known answers."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from touche.features import defence as F
from touche.skeleton import default_skeleton

J = 24


def _state(n: int = 1, seed: int = 0):
    rng = np.random.default_rng(seed)
    p = default_skeleton().rest_positions()[None] + 0.02 * rng.standard_normal((n, J, 3))
    Q = Rotation.random(n * J, random_state=seed).as_quat().reshape(n, J, 4)
    sword = np.array([[0.0, 1.5, 0.9], [0.0, 1.0, 0.3]]) + 0.05 * rng.standard_normal((n, 2, 3))
    opp = np.array([[0.2, 1.4, 0.6], [0.3, 1.6, 1.5]]) + 0.05 * rng.standard_normal((n, 2, 3))
    return p, Q, sword, opp


def test_layout_is_the_five_groups():
    g = F.input_groups(J)
    assert list(g) == ["pose", "blades", "trajectory", "closest", "view"]
    assert g["pose"] == (0, J * 9) and g["view"][1] == F.n_inputs(J) == J * 9 + 12 + 24 + 7 + 2
    assert F.n_outputs(J) == J * 9 + 6


def test_known_answers():
    p = np.zeros((J, 3))
    p[:, 1] = 1.0  # centre of gravity at (0, 1, 0)
    Q = np.tile([0.0, 0.0, 0.0, 1.0], (J, 1))
    sword = np.array([[1.0, 1.0, 0.5], [-1.0, 1.0, 0.5]])  # along X at z = 0.5, tip at +X
    opp = np.array([[0.0, 2.0, 0.7], [0.0, 0.0, 0.7]])  # vertical at z = 0.7, tip up
    hist = np.stack([sword, sword])
    ohist = np.stack([opp, opp])
    x = F.input_features(p, Q, sword, hist, opp, ohist)
    g = F.input_groups(J)
    pose = x[slice(*g["pose"])].reshape(J, 9)
    np.testing.assert_allclose(pose[:, 3:], np.tile([1, 0, 0, 0, 1, 0], (J, 1)), atol=1e-12)
    np.testing.assert_allclose(x[slice(*g["blades"])], [1, 1, 0.5, 1, 0, 0, 0, 2, 0.7, 0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(x[slice(*g["trajectory"])][:6], [1, 1, 0.5, 1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(x[slice(*g["closest"])], [0, 1, 0.5, 0, 1, 0.7, 0.2], atol=1e-12)
    yaw, pitch = x[slice(*g["view"])]
    assert yaw == pytest.approx(0.0) and pitch == pytest.approx(np.arctan2(1.0, 0.7))


def test_history_repeats_the_first_frame_before_the_clip():
    h = F.history_indices(10)
    assert h[0].tolist() == [0, 0] and h[4].tolist() == [1, 0] and h[9].tolist() == [6, 3]
    p, Q, sword, opp = _state(10)
    x = F.clip_features(p, Q, sword, opp)
    g = F.input_groups(J)
    traj = x[:, slice(*g["trajectory"])].reshape(10, 4, 6)
    np.testing.assert_allclose(traj[9, 0], F.blade_features(sword[6]))
    np.testing.assert_allclose(traj[9, 3], F.blade_features(opp[3]))
    np.testing.assert_allclose(traj[0, 1], F.blade_features(sword[0]))


def test_output_round_trip_and_batching():
    p, Q, sword, _ = _state(5, seed=3)
    length = np.linalg.norm(sword[:, 0] - sword[:, 1], axis=-1)
    sword[:, 1] = sword[:, 0] + (sword[:, 1] - sword[:, 0]) * (0.9 / length)[:, None]  # a rigid 0.9 m blade
    y = F.output_vector(p, Q, sword)
    np.testing.assert_allclose(y[:, -3:], F.blade_features(sword)[:, 3:])  # tip and direction
    np.testing.assert_allclose(F.residual_base(F.clip_features(p, Q, sword, sword), J), y)  # laid out like the inputs
    p2, Q2, s2 = F.decode_output(y, J, 0.9)
    np.testing.assert_allclose(p2, p)
    np.testing.assert_allclose(s2, sword)
    dots = np.abs(np.sum(Q2 * Q, axis=-1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-9)
    # decoding repairs non-orthogonal axes into a rotation
    noisy = y + 0.05 * np.random.default_rng(0).standard_normal(y.shape)
    _, axes, _ = F.decode_output_axes(noisy, J, 0.9)
    x, yv = axes[..., :3], axes[..., 3:]
    np.testing.assert_allclose(np.linalg.norm(x, axis=-1), 1.0)
    np.testing.assert_allclose(np.sum(x * yv, axis=-1), 0.0, atol=1e-12)


def test_batched_equals_one_by_one():
    p, Q, sword, opp = _state(4, seed=5)
    hist, ohist = np.stack([sword, sword], 1), np.stack([opp, opp], 1)
    xb = F.input_features(p, Q, sword, hist, opp, ohist)
    for i in range(4):
        np.testing.assert_allclose(xb[i], F.input_features(p[i], Q[i], sword[i], hist[i], opp[i], ohist[i]))


def test_normalisation_stored_and_floored():
    x = np.column_stack([np.random.default_rng(0).normal(3.0, 2.0, 1000), np.zeros(1000)])
    n = F.Normalisation.fit(x)
    assert n.std[1] == pytest.approx(0.01)  # a constant column is not blown up
    back = F.Normalisation.from_tensors(n.tensors("x"), "x")
    np.testing.assert_allclose(back.invert(back.apply(x)), x, atol=1e-5)
    assert abs(float(np.mean(n.apply(x)[:, 0]))) < 1e-5


# --- the runtime's one-frame path equals the batch definition -------------------------------
@pytest.fixture(scope="module")
def defence_clip():
    from collector.synth.fighter import generate_clips

    _, clips = generate_clips(0.05, seed=0)
    return next(c for c in clips if c.kind == "defence")


def test_closest_points_segment_pair_equals_vectorised():
    from touche.geometry import closest_points_segment_pair, closest_points_segments

    rng = np.random.default_rng(7)
    cases = [rng.standard_normal((4, 3)) for _ in range(300)]
    a, b = np.array([0.0, 0, 0]), np.array([1.0, 0, 0])
    cases += [
        np.array([a, b, [0.5, 1, 0], [1.5, 1, 0]]),  # parallel
        np.array([a, b, [2.0, 1, 0], [3.0, 1, 0]]),  # parallel, apart along the line
        np.array([a, a, [-1.0, 1, 0], [1.0, 1, 0]]),  # first a point
        np.array([a, b, [0.3, 1, 0], [0.3, 1, 0]]),  # second a point
        np.array([a, a, [0.0, 2, 0], [0.0, 2, 0]]),  # both points
        np.array([a, b, [3.0, -1, 0], [3.0, 1, 0]]),  # t inside, s clamped
        np.array([a, b, [0.5, 1, 0], [0.5, 3, 0]]),  # t clamped
    ]
    for p1, q1, p2, q2 in cases:
        c1, c2, d = closest_points_segment_pair(p1, q1, p2, q2)
        w1, w2, wd = closest_points_segments(p1, q1, p2, q2)
        np.testing.assert_allclose(c1, w1, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(c2, w2, rtol=1e-12, atol=1e-12)
        assert d == pytest.approx(float(wd), rel=1e-12, abs=1e-12)


def test_one_frame_features_equal_batch_on_real_frames(defence_clip):
    c = defence_clip
    x = F.clip_features(c.joint_pos, c.joint_rot, c.sword, c.opponent_sword)
    axes = F.rotation_axes(c.joint_rot)
    h = F.history_indices(len(x))
    buf = np.empty(x.shape[1])
    for t in range(0, len(x), 7):
        (a, b) = h[t]
        hist = F.blade_features_one(c.sword[a]) + F.blade_features_one(c.sword[b])
        hist += F.blade_features_one(c.opponent_sword[a]) + F.blade_features_one(c.opponent_sword[b])
        got = F.input_features_one(c.joint_pos[t], axes[t], c.sword[t], c.opponent_sword[t], hist, buf)
        assert got is buf
        np.testing.assert_allclose(got, x[t], rtol=1e-6, atol=1e-9)
        given = F.input_features_one(
            c.joint_pos[t], axes[t], c.sword[t], c.opponent_sword[t], hist,
            sword_f=F.blade_features_one(c.sword[t]), opp_f=F.blade_features_one(c.opponent_sword[t]),
        )
        np.testing.assert_array_equal(given, got)
    np.testing.assert_allclose(F.blade_features_one(c.sword[3]), F.blade_features(c.sword[3]), rtol=1e-12)


def test_one_frame_decoding_equals_batch(defence_clip):
    c = defence_clip
    y = F.output_vector(c.joint_pos, c.joint_rot, c.sword)
    y = y + 0.05 * np.random.default_rng(1).standard_normal(y.shape)  # axes no longer orthonormal
    p, axes, sword = F.decode_output_axes(y, J, 0.9)
    for t in range(0, len(y), 11):
        p1, axes1, sword1 = F.decode_output_one(y[t], J, 0.9)
        np.testing.assert_allclose(p1, p[t], rtol=1e-12)
        np.testing.assert_allclose(axes1, axes[t], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(sword1, sword[t], rtol=1e-9, atol=1e-12)
