"""ONNX export of the gesture recogniser (``gesture.onnx`` beside the bundle).

The graph takes raw features ``features`` (1, T, 14) float32, any T, and returns ``probs``
(1, T, 9) and ``progress`` (1, T), the same numbers as the torch model and the numpy runtime
(normalisation is inside the graph). Whole-sequence, causal: output t depends on frames
t-15..t only. The export is checked against torch with onnxruntime on two lengths of random
input before the file is moved into place (``trainers/onnx_export.py``).
"""

from __future__ import annotations

import os
from pathlib import Path

import torch

from touche.runtime.recognizer import MODEL_NAME
from trainers.gesture.model import GestureNet, load_trained
from trainers.onnx_export import export_checked


class ProbsWrapper(torch.nn.Module):
    """The exported graph: probabilities (softmax of the logits) and progress."""

    def __init__(self, model: GestureNet) -> None:
        super().__init__()
        self.model = model

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        logits, progress = self.model(features)
        return torch.softmax(logits, dim=-1), progress


def export_onnx(model: GestureNet, run_dir: str | os.PathLike) -> Path:
    """Write ``RUN/gesture.onnx`` atomically from a torch model (left in the mode it was in)."""
    rf, n_in = model.cfg.receptive_field, model.feature_mean.shape[0]
    gen = torch.Generator().manual_seed(0)
    checks = [
        {"features": (model.feature_mean + model.feature_std * torch.randn(1, n, n_in, generator=gen)).numpy()}
        for n in (2 * rf, 3 * rf + 5)  # any number of frames
    ]
    return export_checked(
        ProbsWrapper(model),
        Path(run_dir) / f"{MODEL_NAME}.onnx",
        example={"features": torch.zeros(1, 2 * rf, n_in)},
        outputs=["probs", "progress"],
        dynamic_axes={"features": {1: "frames"}, "probs": {1: "frames"}, "progress": {1: "frames"}},
        checks=checks,
    )


def export_run(run_dir: str | os.PathLike) -> Path:
    """Re-export ``RUN/gesture.onnx`` from the run's bundle (``touche export gesture RUN``)."""
    return export_onnx(load_trained(run_dir), run_dir)
