"""Parity of the three implementations of the defence network: numpy ≡ torch ≡ ONNX."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from touche.features import defence as F
from touche.runtime.bundle import BundleError
from touche.runtime.synthesis import CharacterPose, DefenceNetwork, DefenceSynthesizer
from touche.skeleton import default_skeleton
from trainers.defence.config import DefenceConfig
from trainers.defence.model import build_model, save_bundle

torch.set_num_threads(1)
SK = default_skeleton()
J = SK.n_joints


@pytest.fixture(scope="module", params=[False, True], ids=["absolute", "residual"])
def model(request):
    cfg = DefenceConfig(grid=(4, 4, 2), hidden=(55, 55), residual=request.param)
    m = build_model(cfg, J, np.array([-0.6, 0.2, 0.3]), blade_length=0.95)
    gen = torch.Generator().manual_seed(1)
    with torch.no_grad():
        for W, b in m.weights():  # make every grid point different
            W.add_(0.05 * torch.randn(W.shape, generator=gen))
            b.add_(0.05 * torch.randn(b.shape, generator=gen))
    rng = np.random.default_rng(0)
    x = rng.normal(size=(500, F.n_inputs(J))) * 0.3 + 0.5
    y = rng.normal(size=(500, F.n_outputs(J))) * 0.2
    m.set_normalisation(F.Normalisation.fit(x), F.Normalisation.fit(y))
    m.set_envelope(y)
    m.eval()
    return m


def _inputs(m, n=64, seed=0):
    g = torch.Generator().manual_seed(seed)
    x = m.x_mean + m.x_std * torch.randn(n, m.dims[0], generator=g)
    tip = m.region_lo - 0.2 + (m.region_size + 0.4) * torch.rand(n, 3, generator=g)  # some outside: clamped
    return x, tip


def test_grid_weights_torch_equal_numpy(model):
    _, tip = _inputs(model, 200)
    net = model.to_numpy(SK)
    with torch.no_grad():
        wt = model.grid_weights(tip).numpy()
    np.testing.assert_allclose(net.grid_weights(tip.numpy()), wt, atol=1e-6)


def test_numpy_runtime_equals_torch(model):
    x, tip = _inputs(model)
    net = model.to_numpy(SK)
    with torch.no_grad():
        want = model(x, tip).numpy()
    got = net.predict(x.numpy(), tip.numpy())
    assert np.max(np.abs(got - want)) <= 1e-5
    one = np.stack([net.predict_one(x[i].numpy(), tip[i].numpy()) for i in range(8)])
    assert np.max(np.abs(one - want[:8])) <= 1e-5


def test_blending_outputs_equals_blending_weights(model):
    x, tip = _inputs(model, 4)
    with torch.no_grad():
        z = (x - model.x_mean) / model.x_std
        w = model.grid_weights(tip)
        want = model.forward_normalised(z, w)
        for i in range(4):  # blend the parameterisations first, then run one plain MLP
            h = z[i]
            for k, (W, b) in enumerate(model.weights()):
                h = h @ torch.einsum("k,kio->io", w[i], W) + w[i] @ b
                h = torch.relu(h) if k < model.n_layers - 1 else h
            torch.testing.assert_close(h, want[i], atol=1e-5, rtol=0)


def test_onnx_equals_torch(model, tmp_path):
    pytest.importorskip("onnxruntime")
    from trainers.defence.export import export_onnx
    from trainers.onnx_export import onnx_error

    path = export_onnx(model, tmp_path)
    x, tip = _inputs(model, 32, seed=3)
    assert onnx_error(model, path, {"features": x.numpy(), "tip": tip.numpy()}) <= 1e-5


def test_bundle_round_trip_and_step(model, tmp_path):
    save_bundle(model, SK, tmp_path, DefenceConfig(), {"train": [], "test": []})
    net = DefenceNetwork.load(tmp_path)
    assert net.skeleton == SK and net.grid_shape == (4, 4, 2)
    pose = CharacterPose(SK.rest_positions(), np.tile([0.0, 0, 0, 1], (J, 1)), np.array([[0.0, 1.5, 0.8], [0.0, 1.0, 0.3]]))
    opp = np.array([[0.1, 1.3, 0.6], [0.2, 1.5, 1.5]])
    got = DefenceSynthesizer(net, pose).step(opp)
    x = F.input_features(pose.joint_pos, pose.joint_rot, pose.sword, np.stack([pose.sword] * 2), opp, np.stack([opp] * 2))
    with torch.no_grad():
        y = model(torch.as_tensor(x[None], dtype=torch.float32), torch.as_tensor(opp[None, 0], dtype=torch.float32)).numpy()[0]
    p, Q, sword = F.decode_output(y, J, model.blade_length)
    np.testing.assert_allclose(got.joint_pos, p, atol=1e-5)
    np.testing.assert_allclose(got.sword, sword, atol=1e-5)
    np.testing.assert_allclose(np.abs(np.sum(got.joint_rot * Q, axis=-1)), 1.0, atol=1e-5)


def test_bad_bundle_is_one_clear_error(tmp_path, model):
    save_bundle(model, SK, tmp_path, DefenceConfig(), {})
    meta = json.loads((tmp_path / "defence.json").read_text())
    meta["model"] = "something-else"
    (tmp_path / "defence.json").write_text(json.dumps(meta))
    with pytest.raises(BundleError, match=r"defence\.json: model is 'something-else', not 'defence-grid-mlp'"):
        DefenceNetwork.load(tmp_path)
    with pytest.raises(BundleError, match="no trained 'defence' model"):
        DefenceNetwork.load(tmp_path.parent)


def test_gradients_reach_only_the_blended_grid_points(model):
    from touche.runtime.catmull_rom import grid_points

    pts = grid_points(model.region_lo.numpy(), model.region_size.numpy(), model.grid)
    x, _ = _inputs(model, 3)
    tip = torch.as_tensor(np.repeat(pts[5:6], 3, axis=0), dtype=torch.float32)  # exactly on grid point 5
    model.zero_grad()
    model.train(False)
    model(x, tip).pow(2).sum().backward()
    g = model.W0.grad.abs().sum(dim=(1, 2))
    others = torch.cat([g[:5], g[6:]])
    assert g[5] > 0 and others.max() < 1e-5 * g[5]  # (float32 tip: neighbours get ~1e-7 of the weight)
    model.zero_grad()
    tip = tip + torch.tensor([0.05, 0.05, 0.05])  # between points: several sets learn, smoothly weighted
    model(x, tip).pow(2).sum().backward()
    assert torch.count_nonzero(model.W0.grad.abs().sum(dim=(1, 2))) > 1
    model.zero_grad()
