"""The torch model: the paper's defaults, and parity torch == numpy streaming == ONNX."""

import numpy as np
import pytest
import torch

from touche import ToucheError
from touche.features.gesture import FeatureNormalizer, stream_features
from touche.runtime.bundle import load_model, save_model
from touche.runtime.recognizer import ConvNet, GestureRecognizer, StreamingConvNet, softmax
from trainers.gesture.config import GestureConfig, preset_config
from trainers.gesture.model import GestureNet, bundle_meta, bundle_tensors, model_from_bundle, predict
from trainers.gesture.toy import toy_stream


@pytest.fixture(autouse=True)
def _one_thread():
    torch.set_num_threads(1)


def test_default_config_is_the_papers_network():
    cfg = GestureConfig()
    assert (cfg.channels, cfg.kernel_size, cfg.dilations, cfg.dropout, cfg.n_classes) == (100, 4, (4, 1), 0.5, 9)
    assert cfg.receptive_field == 16
    paper = preset_config("paper")
    assert (paper.batch_size, paper.window, paper.steps) == (175, 2000, 6200)
    assert GestureConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ToucheError, match="unknown gesture config keys: colour"):
        GestureConfig.from_dict({**cfg.to_dict(), "colour": 1})
    with pytest.raises(ToucheError, match="unknown preset"):
        preset_config("huge")
    with pytest.raises(ToucheError, match="steps must be int"):
        preset_config("quick", steps="many")
    with pytest.raises(ToucheError, match="dropout"):
        preset_config("quick", dropout=1.0)
    with pytest.raises(ToucheError, match="dilations"):
        GestureConfig(dilations=(4, 0))
    assert preset_config("quick", dilations=[2, 2], progress_dilations=[]).receptive_field == 13
    assert GestureConfig(progress_dilations=(8, 4, 1)).receptive_field == 40  # the wider stack's
    with pytest.raises(ToucheError, match="progress_dilations"):
        GestureConfig(progress_dilations=(0,))
    with pytest.raises(ToucheError, match="progress_dropout"):
        GestureConfig(progress_dropout=1.0)
    m = GestureNet(cfg)
    logits, prog = m.eval()(torch.zeros(2, 40, 14))
    assert logits.shape == (2, 40, 9) and prog.shape == (2, 40)


# the paper's network, and the one whose progress head has layers of its own
NETWORKS = {"paper": {}, "progress layers": {"progress_dilations": (8, 4, 1), "progress_channels": 24},
            "rates": {"feature_rates": True, "progress_dilations": (8, 4, 1), "progress_channels": 24}}


def _trained_like_model(seed=0, network="paper"):
    """The network with random weights and real normalisation (no training needed)."""
    torch.manual_seed(seed)
    stream = toy_stream(seed=seed, n_gestures=5)
    cfg = GestureConfig(**NETWORKS[network])
    x = stream_features(stream, cfg.features)
    model = GestureNet(cfg)
    model.set_normalizer(FeatureNormalizer.fit([x]))
    with torch.no_grad():  # larger weights than the initialisation make the parity test sharper
        for p in model.parameters():
            p.mul_(2.0)
    return model.eval(), stream, x


@pytest.mark.parametrize("network", list(NETWORKS))
def test_numpy_streaming_equals_torch_on_a_stream(tmp_path, network):
    model, stream, x = _trained_like_model(network=network)
    probs_t, prog_t = predict(model, x)
    with torch.no_grad():
        logits_t = model(torch.from_numpy(x)[None])[0][0].numpy()
    save_model(tmp_path, "gesture", bundle_tensors(model), bundle_meta(model))
    tensors, meta = load_model(tmp_path, "gesture")
    net = ConvNet.from_tensors(tensors, meta)
    assert net.receptive_field == model.cfg.receptive_field == (40 if network != "paper" else 16)
    st = StreamingConvNet(net)
    out = [st.step(x[i]) for i in range(len(x))]
    logits_s = np.array([o[0] for o in out])
    prog_s = np.array([o[1] for o in out])
    assert np.abs(logits_t).max() > 1.0  # not a trivially small output
    np.testing.assert_allclose(logits_s, logits_t, atol=1e-5)
    np.testing.assert_allclose(softmax(logits_s), probs_t, atol=1e-5)
    np.testing.assert_allclose(prog_s, prog_t, atol=1e-5)
    # and the whole recogniser, poses in, frame by frame
    rec = GestureRecognizer.load(tmp_path)
    got = np.array([rec.update(stream.head[i], stream.left[i], stream.right[i]).probs for i in range(stream.n_frames)])
    np.testing.assert_allclose(got, probs_t, atol=1e-5)
    # the bundle rebuilds the same torch model
    again = model_from_bundle(tensors, meta)
    np.testing.assert_allclose(predict(again, x)[0], probs_t, atol=1e-7)


@pytest.mark.parametrize("network", list(NETWORKS))
def test_onnx_equals_torch(tmp_path, network):
    ort = pytest.importorskip("onnxruntime")
    from trainers.gesture.export import export_onnx

    model, _, x = _trained_like_model(1, network)
    path = export_onnx(model, tmp_path)
    assert path == tmp_path / "gesture.onnx"
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    probs_t, prog_t = predict(model, x)
    for n in (len(x), 17):  # any number of frames
        probs_o, prog_o = sess.run(None, {"features": x[None, :n]})
        np.testing.assert_allclose(probs_o[0], probs_t[:n], atol=1e-5)
        np.testing.assert_allclose(prog_o[0], prog_t[:n], atol=1e-5)
    assert not list(tmp_path.glob(".*tmp*"))
    assert not model.training  # export leaves the model as it found it
