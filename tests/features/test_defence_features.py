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
