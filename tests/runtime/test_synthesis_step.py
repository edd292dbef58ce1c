"""The runtime's fast per-frame step equals the batch definition (features, network, decoding)."""

from __future__ import annotations

import numpy as np
import pytest

from touche.features import defence as F
from touche.runtime.kernels import HAVE_NUMBA, blended_layer, blended_layer_numpy, decode_output
from touche.runtime.synthesis import CharacterPose, DefenceNetwork, DefenceSynthesizer
from touche.skeleton import default_skeleton

SK = default_skeleton()
J = SK.n_joints


def _network(seed: int = 0, residual: bool = True, hidden: int = 20) -> DefenceNetwork:
    rng = np.random.default_rng(seed)
    n_in, n_out, k = F.n_inputs(J), F.n_outputs(J), 4 * 4 * 2
    dims = [n_in, hidden, hidden, n_out]
    t = {}
    for i in range(3):  # biases centred below zero: many hidden units are 0 after the ReLU
        t[f"W{i}"] = (rng.standard_normal((k, dims[i], dims[i + 1])) / np.sqrt(dims[i])).astype(np.float32)
        t[f"b{i}"] = (0.3 * rng.standard_normal((k, dims[i + 1])) - (0.2 if i < 2 else 0.0)).astype(np.float32)
    t["x_mean"] = rng.standard_normal(n_in).astype(np.float32)
    t["x_std"] = (0.5 + rng.random(n_in)).astype(np.float32)
    t["y_mean"] = np.zeros(n_out, np.float32)
    t["y_std"] = np.full(n_out, 0.01, np.float32)
    meta = {
        "n_joints": J, "blade_length_m": 0.9, "residual": residual, "n_layers": 3,
        "grid": {"shape": [4, 4, 2], "lo": [-0.6, 0.2, 0.3], "size": [1.2, 2.0, 0.7]},
    }
    return DefenceNetwork(t, meta)


def _player(t: int) -> np.ndarray:
    return np.array([[0.1, 1.3, 0.6], [0.2, 1.5, 1.5]]) + 0.25 * np.sin(t / 9.0 + np.arange(6).reshape(2, 3))


class _BatchSynthesizer:
    """The loop written with the batch functions only: the definition the fast step must equal."""

    def __init__(self, net: DefenceNetwork, pose: CharacterPose) -> None:
        self.net, self.pose = net, pose
        self.swords, self.opps = [pose.sword] * 7, []

    def set_pose(self, pose: CharacterPose) -> None:
        self.pose, self.swords[-1] = pose, pose.sword

    def step(self, opp: np.ndarray) -> CharacterPose:
        self.opps = [opp] * 7 if not self.opps else self.opps[1:] + [opp]
        sh, oh = np.array([self.swords[3], self.swords[0]]), np.array([self.opps[3], self.opps[0]])
        pose = self.pose
        x = F.input_features_axes(pose.joint_pos[None], pose.axes[None], pose.sword[None], sh[None], opp[None], oh[None])
        y = self.net.predict(x, opp[None, 0])
        p, axes, sword = F.decode_output_axes(y, J, self.net.blade_length)
        self.pose = CharacterPose(p[0], None, sword[0], axes=axes[0])
        self.swords = self.swords[1:] + [self.pose.sword]
        return self.pose


def _first() -> CharacterPose:
    return CharacterPose(SK.rest_positions(), np.tile([0.0, 0, 0, 1], (J, 1)), np.array([[0.1, 1.5, 0.8], [0.0, 1.0, 0.3]]))


COMPILED = [False, pytest.param(True, marks=pytest.mark.skipif(not HAVE_NUMBA, reason="numba is not installed"))]


@pytest.mark.parametrize("compiled", COMPILED)
@pytest.mark.parametrize("residual", [True, False])
def test_predict_one_equals_batch_predict(residual, compiled):
    net = _network(1, residual)
    net.compiled = compiled
    rng = np.random.default_rng(2)
    x = np.asarray(net.x_norm.mean, np.float64) + rng.standard_normal((40, F.n_inputs(J))) * net.x_norm.std
    tip = net.region_lo + rng.random((40, 3)) * net.region_size * 1.2 - 0.1 * net.region_size  # some outside
    want = net.predict(x, tip)
    got = np.stack([net.predict_one(x[i], tip[i]) for i in range(len(x))])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-5 * max(1.0, float(np.abs(want).max())))


@pytest.mark.parametrize("compiled", COMPILED)
def test_predict_one_with_every_hidden_unit_off(compiled):
    net = _network(3)
    net.compiled = compiled
    for i in range(2):  # every hidden unit below zero: the layers after read no rows at all
        net._bias_cat[:, net._bias_slices[i]] = -1e3
        net._bias[i][:] = -1e3
    x, tip = np.asarray(net.x_norm.mean, np.float64), np.array([0.0, 1.2, 0.6])
    np.testing.assert_allclose(net.predict_one(x, tip), net.predict(x[None], tip[None])[0], atol=1e-6)


@pytest.mark.parametrize("compiled", COMPILED)
def test_fast_step_equals_batch_loop_with_set_pose_and_reset(compiled):
    net = _network(4)
    net.compiled = compiled
    first = _first()
    fast, ref = DefenceSynthesizer(net, first), _BatchSynthesizer(net, first)
    worst = 0.0
    for t in range(60):
        if t == 25:  # the pose shown replaced (e.g. blended with a clip), history kept
            shown = CharacterPose(fast.pose.joint_pos + 0.01, None, fast.pose.sword + [0.02, 0.0, -0.01], axes=fast.pose.axes)
            fast.set_pose(shown)
            ref.set_pose(shown)
        if t == 45:
            fast.reset(first)
            ref = _BatchSynthesizer(net, first)
        a, b = fast.step(_player(t)), ref.step(_player(t))
        for u, v in ((a.joint_pos, b.joint_pos), (a.axes, b.axes), (a.sword, b.sword)):
            worst = max(worst, float(np.max(np.abs(u - v))))
    assert worst <= 1e-5
    assert np.all(np.isfinite(fast.pose.joint_rot))


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba is not installed")
@pytest.mark.parametrize("zeros", [0.0, 0.3, 0.7, 1.0])
@pytest.mark.parametrize("relu", [True, False])
def test_compiled_layer_equals_numpy_twin(zeros, relu):
    rng = np.random.default_rng(int(zeros * 10) + relu)
    n_in, k, n_out = 55, 32, 37
    h = rng.standard_normal(n_in).astype(np.float32)
    h[rng.random(n_in) < zeros] = 0.0
    w = rng.dirichlet(np.ones(k)).astype(np.float32)
    cat = rng.standard_normal((n_in, k * n_out)).astype(np.float32)
    wb = rng.standard_normal(n_out).astype(np.float32)
    got = blended_layer(h, w, cat, wb, relu)
    want = blended_layer_numpy(h, w, cat, wb, relu)
    # the definition, in float64: Σ_k w_k (h W_k) + wb
    ref = np.einsum("k,iko,i->o", w.astype(np.float64), cat.reshape(n_in, k, n_out).astype(np.float64), h.astype(np.float64)) + wb
    if relu:
        ref = np.maximum(ref, 0.0)
    assert got.dtype == np.float32 and got.shape == (n_out,)
    np.testing.assert_allclose(got, ref, atol=1e-4)
    np.testing.assert_allclose(want, ref, atol=1e-4)
    np.testing.assert_allclose(got, want, atol=1e-5)


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba is not installed")
def test_compiled_decoding_equals_the_definition():
    rng = np.random.default_rng(5)
    ys = rng.standard_normal((50, F.n_outputs(J))).astype(np.float32)
    ys[0, 3:9] = 0.0  # a joint with zero axes and
    ys[1, 12:15] = ys[1, 15:18]  # one with X parallel to Y: the floors keep them finite
    ys[2, -3:] = 0.0  # a zero blade direction
    for y in ys:
        got, want = decode_output(y, J, 0.9), F.decode_output_one(y, J, 0.9)
        for g, w in zip(got, want):
            assert g.shape == w.shape and g.dtype == np.float64 and np.all(np.isfinite(g))
            np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-12)
