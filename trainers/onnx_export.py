"""ONNX export, checked against torch with onnxruntime before the file is moved into place.

Both models export the same way: trace the module on example inputs (the TorchScript
exporter: the dynamo one needs onnxscript, which is not a dependency), run the written graph
with onnxruntime on check inputs, compare every output with torch's, and commit the file
atomically only when the largest difference is within ``atol``.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import torch

from touche import ToucheError
from touche.data import atomic

OPSET = 17


def export_checked(
    module: torch.nn.Module,
    path: str | os.PathLike,
    *,
    example: dict[str, torch.Tensor],
    outputs: list[str],
    dynamic_axes: dict[str, dict[int, str]],
    checks: list[dict[str, np.ndarray]],
    atol: float = 1e-4,
) -> Path:
    """Write ``path`` from ``module`` (inputs named and ordered as ``example``), checked on ``checks``."""
    path = Path(path)
    tmp = atomic.temp_path_for(path)
    modes = {m: m.training for m in module.modules()}  # restored afterwards, submodules included
    module.eval()
    try:
        with torch.no_grad(), warnings.catch_warnings():
            # torch 2.9+ calls the TorchScript exporter legacy, and it warns about its own
            # internals (tracing, constant folding of Pad's slices); the result is checked
            # against torch below instead
            warnings.simplefilter("ignore")
            torch.onnx.export(
                module, tuple(example.values()), str(tmp), input_names=list(example), output_names=outputs,
                dynamic_axes=dynamic_axes, opset_version=OPSET, dynamo=False,
            )
        err = max(onnx_error(module, tmp, feeds) for feeds in checks)
        if not err <= atol:
            raise ToucheError(f"{path}: the ONNX export differs from torch by {err:.3g} (> {atol})")
        atomic.commit(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
        for m, training in modes.items():
            m.training = training
    return path


def onnx_error(module: torch.nn.Module, path: str | os.PathLike, feeds: dict[str, np.ndarray]) -> float:
    """Largest absolute difference between onnxruntime and torch over every output, same inputs."""
    import onnxruntime as ort

    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    feeds = {k: np.asarray(v, dtype=np.float32) for k, v in feeds.items()}
    got = sess.run(None, feeds)
    with torch.no_grad():
        want = module(*(torch.from_numpy(v) for v in feeds.values()))
    want = want if isinstance(want, tuple) else (want,)
    return max(float(np.max(np.abs(g - w.numpy()))) for g, w in zip(got, want))
