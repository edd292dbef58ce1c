"""Time per frame of the streaming gesture recogniser against torch and onnxruntime.

    .venv/bin/python bench/bench_recognizer.py [--run RUN] [--frames N]

Streaming numpy (per-layer ring buffers, one frame in) against the two ways to run the same
network without a streaming state: torch on the last window (the receptive field) every frame, and
onnxruntime on the same window. All on one thread, in one process, on the same frames.
Prints microseconds per frame and ratios; asserts nothing (timings vary with the machine).
Without --run it uses the paper's network with random weights (the weights change the cost
only through the inputs that are 0 after a ReLU, which the compiled loops skip). With --run it also times the paper's network (random weights) streaming
in the same process, the two interleaved, best of nine each: the baseline the 10 us target
was set for, beside the run's network (the quick preset's has progress layers of its own and
reads the features' rates, 28 inputs).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _best_of(fn, n_frames: int, repeats: int = 3) -> float:
    """Best of ``repeats`` runs, microseconds per frame."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, (time.perf_counter() - t0) / n_frames * 1e6)
    return best


def _best_interleaved(fns: dict, n_frames: int, rounds: int = 9) -> dict[str, float]:
    """Best of ``rounds`` per function, the functions taking turns (a busy moment hits all alike)."""
    best = dict.fromkeys(fns, float("inf"))
    for _ in range(rounds):
        for name, fn in fns.items():
            best[name] = min(best[name], _best_of(fn, n_frames, repeats=1))
    return best


def _paper_bundle(x: np.ndarray, folder: str):
    """The paper's network with random weights (normalised on ``x``), saved as a bundle in
    ``folder``: (the torch model, the folder)."""
    import torch

    from touche.features.gesture import FeatureNormalizer
    from touche.runtime.bundle import save_model
    from trainers.gesture.config import GestureConfig
    from trainers.gesture.model import GestureNet, bundle_meta, bundle_tensors

    torch.manual_seed(0)
    model = GestureNet(GestureConfig())
    model.set_normalizer(FeatureNormalizer.fit([x]))
    model.eval()
    save_model(Path(folder), "gesture", bundle_tensors(model), bundle_meta(model))
    return model, Path(folder)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", help="a run folder with gesture.safetensors/.json/.onnx (default: random weights)")
    ap.add_argument("--frames", type=int, default=3000)
    args = ap.parse_args()

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import onnxruntime as ort
    import torch

    from touche.features.gesture import stream_features
    from touche.runtime.kernels import HAVE_NUMBA
    from touche.runtime.recognizer import GestureRecognizer
    from trainers.gesture.config import GestureConfig
    from trainers.gesture.export import export_onnx
    from trainers.gesture.model import load_trained
    from trainers.gesture.toy import toy_stream

    torch.set_num_threads(1)
    stream = toy_stream("bench", seed=0, n_gestures=max(4, args.frames // 80))
    x_paper = stream_features(stream, GestureConfig().features)[: args.frames]  # the paper's 14 features
    tmp = None
    if args.run:
        run = Path(args.run)
        model = load_trained(run)
        onnx_path = run / "gesture.onnx"
        if not onnx_path.exists():
            tmp = tempfile.TemporaryDirectory()
            onnx_path = export_onnx(model, tmp.name)
    else:
        tmp = tempfile.TemporaryDirectory()
        model, run = _paper_bundle(x_paper, tmp.name)
        onnx_path = export_onnx(model, run)
    rec = GestureRecognizer.load(run)
    x = stream_features(stream, rec.spec)[: args.frames]  # the run's features: 14, or 28 with the rates
    n = len(x)
    rf = rec.net.receptive_field
    head, left, right = stream.head.astype(np.float64), stream.left.astype(np.float64), stream.right.astype(np.float64)

    def numpy_net():
        rec.stream.reset()
        step = rec.stream.step
        for i in range(n):
            step(x[i])

    def numpy_net_plain():  # the same network without the compiled loops (the numpy twin)
        rec.stream.compiled = False
        try:
            numpy_net()
        finally:
            rec.stream.compiled = HAVE_NUMBA

    def numpy_full():
        rec.reset()
        update = rec.update
        for i in range(n):
            update(head[i], left[i], right[i])

    xt = torch.from_numpy(np.concatenate([np.repeat(x[:1], rf - 1, 0), x]))[None]  # (1, rf-1+T, F)

    def torch_window():
        with torch.inference_mode():
            for i in range(n):
                model(xt[:, i : i + rf])

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    sess = ort.InferenceSession(str(onnx_path), opts, providers=["CPUExecutionProvider"])
    xo = xt.numpy()

    def onnx_window():
        for i in range(n):
            sess.run(None, {"features": xo[:, i : i + rf]})

    def onnx_sequence():
        sess.run(None, {"features": x[None]})

    # check that the contenders compute the same thing before timing them
    rec.stream.reset()
    last = None
    for i in range(n):
        last = rec.stream.step(x[i])
    with torch.inference_mode():
        lt = model(xt[:, n - 1 : n - 1 + rf])[0][0, -1].numpy()
    assert np.allclose(last[0], lt, atol=1e-4), "numpy and torch disagree"

    results = {
        "numpy streaming, network only": _best_of(numpy_net, n),
        "numpy streaming, network only, without compiled loops": _best_of(numpy_net_plain, n),
        "numpy streaming, poses in (features + network + events)": _best_of(numpy_full, n),
        f"torch, {rf}-frame window each frame": _best_of(torch_window, n),
        f"onnxruntime, {rf}-frame window each frame": _best_of(onnx_window, n),
        "onnxruntime, whole sequence at once (offline)": _best_of(onnx_sequence, n),
    }
    base = results["numpy streaming, network only"]
    print(f"gesture recogniser, {n} frames, receptive field {rf}, one thread; torch {torch.__version__}, onnxruntime {ort.__version__}; "
          f"compiled loops {'on (numba)' if HAVE_NUMBA else 'off (numba is not installed)'}")
    print(f"{'':58} {'us/frame':>9} {'x numpy':>8}")
    for name, us in results.items():
        print(f"{name:58} {us:9.2f} {us / base:8.2f}")
    print("target: <= 10 us per frame for the streaming network (the paper's)")
    if args.run:
        with tempfile.TemporaryDirectory() as folder:
            paper = GestureRecognizer.load(_paper_bundle(x_paper, folder)[1]).stream

            def paper_net():
                paper.reset()
                for i in range(n):
                    paper.step(x_paper[i])

            both = _best_interleaved({"the run's network": numpy_net, "the paper's network": paper_net}, n)
        ours, theirs = both["the run's network"], both["the paper's network"]
        print(f"streaming, interleaved, best of 9: the run's network {ours:.2f} us/frame, the paper's {theirs:.2f} "
              f"(x {ours / theirs:.2f})")
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
