"""Export of the defence model to ONNX, the grid blending inside the graph.

``defence.onnx`` takes ``features`` (B, F) (raw, as ``touche.features.defence.input_features``
makes them) and ``tip`` (B, 3) (the player's blade tip) and returns ``pose`` (B, O) (raw:
``touche.features.defence.decode_output`` turns it into a pose). Normalisation, the clamped
Catmull-Rom weights and the blended layers are all in the graph. The export is checked against
torch with onnxruntime before the file is moved into place (``trainers/onnx_export.py``).
"""

from __future__ import annotations

import os
from pathlib import Path

import torch

from touche.runtime.synthesis import MODEL_NAME
from trainers.defence.model import GridBlendedMLP, load_trained
from trainers.onnx_export import export_checked


def export_onnx(model: GridBlendedMLP, run_dir: str | os.PathLike) -> Path:
    """Write ``RUN/defence.onnx`` atomically from a torch model (left in the mode it was in)."""
    gen = torch.Generator().manual_seed(0)
    x = model.x_mean + model.x_std * torch.randn(4, model.dims[0], generator=gen)
    tip = model.region_lo + model.region_size * torch.rand(4, 3, generator=gen)
    return export_checked(
        model,
        Path(run_dir) / f"{MODEL_NAME}.onnx",
        example={"features": x, "tip": tip},
        outputs=["pose"],
        dynamic_axes={"features": {0: "batch"}, "tip": {0: "batch"}, "pose": {0: "batch"}},
        checks=[{"features": x.numpy(), "tip": tip.numpy()}],
    )


def export_run(run_dir: str | os.PathLike) -> Path:
    """Re-export ``RUN/defence.onnx`` from the run's bundle (``touche export defence RUN``)."""
    return export_onnx(load_trained(run_dir), run_dir)
