"""Time per frame of the defence runtime (numpy) against torch and ONNX on the same input.

    .venv/bin/python bench/bench_defence.py [--run RUN] [--frames N]

Without ``--run`` a model of the paper's size (4 × 4 × 2 grid, two hidden layers of 55) with
random weights is timed (the cost depends on the weights only through the share of hidden
units that are 0; a trained run is the realistic case). Prints µs per frame for: a floor (the
three dense products alone), the network alone (numpy ``predict_one`` with and without its
compiled loops, torch, onnxruntime), and a whole synthesis step
(features of the fed-back pose + network + decoding), with and without producing quaternions,
numpy vs the same step with torch as the network, and vs a baseline step written with the
batch feature, network and decoding functions (the runtime's path before its one-frame
functions). Target: <= 200 µs per frame.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from touche.features import defence as F
from touche.runtime.kernels import HAVE_NUMBA
from touche.runtime.synthesis import CharacterPose, DefenceNetwork, DefenceSynthesizer
from touche.skeleton import default_skeleton
from trainers.defence.config import DefenceConfig
from trainers.defence.model import build_model, load_trained


def _time(fn, frames: int, repeats: int = 5) -> float:
    """Best of ``repeats`` mean µs per call over ``frames`` calls (the machine is shared)."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(frames):
            fn()
        best = min(best, (time.perf_counter() - t0) / frames * 1e6)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", help="a trained run folder (default: a random model of the paper's size)")
    ap.add_argument("--frames", type=int, default=500)
    args = ap.parse_args()
    torch.set_num_threads(1)
    sk = default_skeleton()
    if args.run:
        model = load_trained(args.run)
        net = DefenceNetwork.load(args.run)
    else:
        model = build_model(DefenceConfig(), sk.n_joints, np.array([-0.6, 0.1, 0.3]))
        with torch.no_grad():
            for W, _b in model.weights():
                W.add_(0.02 * torch.randn(W.shape))
        model.eval()
        net = model.to_numpy(sk)
    pose = CharacterPose(sk.rest_positions(), np.tile([0.0, 0, 0, 1], (sk.n_joints, 1)), np.array([[0.1, 1.5, 0.8], [0.0, 1.0, 0.3]]))
    opp = np.array([[0.1, 1.3, 0.6], [0.2, 1.5, 1.5]])
    x = F.input_features(pose.joint_pos, pose.joint_rot, pose.sword, np.stack([pose.sword] * 2), opp, np.stack([opp] * 2))
    xt, tipt = torch.as_tensor(x[None], dtype=torch.float32), torch.as_tensor(opp[None, 0], dtype=torch.float32)
    with torch.no_grad():
        diff = float(np.max(np.abs(net.predict_one(x, opp[0]) - model(xt, tipt).numpy()[0])))
    n = args.frames
    print(f"defence network: grid {net.grid_shape}, layers {model.dims}, {net.n_grid} parameter sets")
    print(f"numpy vs torch, same input: max |difference| {diff:.2e}")

    # --- the network alone ---------------------------------------------------------------
    t_np = _time(lambda: net.predict_one(x, opp[0]), n)
    net.compiled = False  # the same path without the compiled loops (hidden layers and decoding in numpy)
    t_np_plain = _time(lambda: net.predict_one(x, opp[0]), n)
    net.compiled = HAVE_NUMBA

    def torch_once():
        with torch.no_grad():
            return model(xt, tipt)

    t_torch = _time(torch_once, n)
    t_onnx = None
    try:
        import onnxruntime as ort

        from trainers.defence.export import export_onnx

        with tempfile.TemporaryDirectory() as tmp:
            path = export_onnx(model, tmp)
            opts = ort.SessionOptions()
            opts.intra_op_num_threads = 1
            sess = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
            feeds = {"features": x[None].astype(np.float32), "tip": opp[None, 0].astype(np.float32)}
            t_onnx = _time(lambda: sess.run(["pose"], feeds), n)
    except ImportError:
        pass
    # the floor of a memory-bound network: only the products of every grid point's weights
    # (3.8 MB of float32 at the paper's size), no blending, no ReLU sparsity
    vecs = [np.ones(cat.shape[0], np.float32) for cat in net._cat]
    t_floor = _time(lambda: [v @ cat for v, cat in zip(vecs, net._cat)], n)
    mb = sum(cat.nbytes for cat in net._cat) / 1e6
    print("network only (µs/frame):")
    print(f"  floor: the {len(vecs)} dense products alone ({mb:.1f} MB of weights) {t_floor:8.1f}")
    print(f"  numpy        {t_np:8.1f}   (hidden layers {'compiled, numba' if HAVE_NUMBA else 'in numpy: numba is not installed'})")
    print(f"  numpy without compiled loops {t_np_plain:8.1f}   ratio {t_np_plain / t_np:.2f}")
    print(f"  torch        {t_torch:8.1f}   numpy is {t_torch / t_np:.2f}x faster" if t_np < t_torch else f"  torch        {t_torch:8.1f}   numpy is {t_np / t_torch:.2f}x slower")
    if t_onnx is not None:
        print(f"  onnxruntime  {t_onnx:8.1f}   ratio numpy/onnx {t_np / t_onnx:.2f}")

    # --- a whole synthesis step ----------------------------------------------------------
    synth = DefenceSynthesizer(net, pose)
    for _ in range(30):
        synth.step(opp)
    t_step = _time(lambda: synth.step(opp), n)
    net.compiled = False
    t_step_plain = _time(lambda: synth.step(opp), n)
    net.compiled = HAVE_NUMBA
    t_step_q = _time(lambda: synth.step(opp).joint_rot, n)

    class TorchNet:  # the same step with torch as the network
        n_joints, blade_length, compiled = net.n_joints, net.blade_length, net.compiled  # the same decoding

        def predict_one(self, xx, tip):
            with torch.no_grad():
                return model(torch.as_tensor(xx[None], dtype=torch.float32), torch.as_tensor(tip[None], dtype=torch.float32)).numpy()[0]

    synth_t = DefenceSynthesizer(net, pose)
    synth_t.network = TorchNet()
    t_step_torch = _time(lambda: synth_t.step(opp), n)

    # baseline: the same step written with the batch functions (features, predict, decoding) on
    # a batch of one, as the runtime did before its one-frame path
    hist = {"sword": [pose.sword] * 7, "opp": [opp] * 7, "pose": pose}

    def batch_step():
        hist["opp"] = hist["opp"][1:] + [opp]
        s, o, ps = hist["sword"], hist["opp"], hist["pose"]
        xb = F.input_features_axes(ps.joint_pos, ps.axes, ps.sword, np.array([s[3], s[0]]), opp, np.array([o[3], o[0]]))
        p, axes, sword = F.decode_output_axes(net.predict(xb[None], opp[None, 0])[0], net.n_joints, net.blade_length)
        hist["pose"] = CharacterPose(p, None, sword, axes=axes)
        hist["sword"] = s[1:] + [sword]

    t_step_batch = _time(batch_step, n)
    t_np_batch = _time(lambda: net.predict(x[None], opp[None, 0]), n)
    print("synthesis step: features + network + decoding (µs/frame):")
    print(f"  numpy runtime              {t_step:8.1f}   (target <= 200)")
    print(f"  numpy runtime without compiled loops {t_step_plain:8.1f}   ratio {t_step_plain / t_step:.2f}")
    print(f"  baseline: batch functions  {t_step_batch:8.1f}   runtime is {t_step_batch / t_step:.2f}x faster (network alone, batch of one: {t_np_batch:.1f})")
    print(f"  numpy runtime + quaternions {t_step_q:7.1f}")
    print(f"  same step, torch network   {t_step_torch:8.1f}   ratio torch/numpy {t_step_torch / t_step:.2f}")


if __name__ == "__main__":
    main()
