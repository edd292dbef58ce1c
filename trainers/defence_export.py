"""Export of the defence model to ONNX, the grid blending inside the graph.

``defence.onnx`` takes ``features`` (B, F) (raw, as ``touche.features.defence.input_features``
makes them) and ``tip`` (B, 3) (the player's blade tip) and returns ``pose`` (B, O) (raw:
``touche.features.defence.decode_output`` turns it into a pose). Normalisation, the clamped
Catmull-Rom weights and the blended layers are all in the graph. The export is checked against
torch with onnxruntime before the file is moved into place.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import torch

from touche import ToucheError
from touche.data import atomic

ONNX_NAME = "defence.onnx"


def export_onnx(model, run_dir: str | Path, *, check: bool = True, atol: float = 1e-4) -> Path:
    """Write ``RUN/defence.onnx`` from a :class:`trainers.defence.GridBlendedMLP`."""
    run_dir = Path(run_dir)
    target = run_dir / ONNX_NAME
    tmp = atomic.temp_path_for(target)
    model.eval()
    n_in = model.dims[0]
    gen = torch.Generator().manual_seed(0)
    x = model.x_mean + model.x_std * torch.randn(4, n_in, generator=gen)
    tip = model.region_lo + model.region_size * torch.rand(4, 3, generator=gen)
    with torch.no_grad(), warnings.catch_warnings():
        # torch 2.9+ calls the TorchScript exporter legacy (and it warns about its own
        # internals); the dynamo one needs onnxscript, which is not a dependency. The result is
        # checked against torch below.
        warnings.simplefilter("ignore", DeprecationWarning)
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        torch.onnx.export(
            model, (x, tip), str(tmp), input_names=["features", "tip"], output_names=["pose"],
            dynamic_axes={"features": {0: "batch"}, "tip": {0: "batch"}, "pose": {0: "batch"}},
            opset_version=17, dynamo=False,
        )
    if check:
        err = onnx_error(model, tmp, x.numpy(), tip.numpy())
        if err > atol:
            tmp.unlink(missing_ok=True)
            raise ToucheError(f"{target}: the ONNX export differs from torch by {err:.3g} (> {atol})")
    atomic.commit(tmp, target)
    return target


def onnx_error(model, path: str | Path, x: np.ndarray, tip: np.ndarray) -> float:
    """Largest absolute difference between onnxruntime and torch on the same input."""
    import onnxruntime as ort

    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    got = sess.run(["pose"], {"features": x.astype(np.float32), "tip": tip.astype(np.float32)})[0]
    with torch.no_grad():
        want = model(torch.as_tensor(x, dtype=torch.float32), torch.as_tensor(tip, dtype=torch.float32)).numpy()
    return float(np.max(np.abs(got - want)))


def export_run(run_dir: str | Path) -> Path:
    """Re-export the bundle of a finished run (``touche export defence RUN``)."""
    from trainers.defence import load_trained

    return export_onnx(load_trained(run_dir), run_dir)
