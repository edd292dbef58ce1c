"""ONNX export of the gesture recogniser (``gesture.onnx`` beside the bundle).

The graph takes raw features ``features`` (1, T, 14) float32, any T, and returns ``probs``
(1, T, 9) and ``progress`` (1, T), the same numbers as the torch model and the numpy runtime
(normalisation is inside the graph). Whole-sequence, causal: output t depends on frames
t-15..t only.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import torch

from touche.data import atomic
from touche.runtime.bundle import load_model
from touche.runtime.recognizer import MODEL_NAME
from trainers.gesture import GestureNet, model_from_bundle

OPSET = 17


class _ProbsWrapper(torch.nn.Module):
    def __init__(self, model: GestureNet) -> None:
        super().__init__()
        self.model = model

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        logits, progress = self.model(features)
        return torch.softmax(logits, dim=-1), progress


def export_onnx(model: GestureNet, path: str | os.PathLike) -> Path:
    """Write ``path`` atomically from a torch model (eval mode, CPU)."""
    path = Path(path)
    was_training = model.training
    wrapper = _ProbsWrapper(model).eval()  # the exporter restores the wrapper's mode afterwards
    example = torch.zeros(1, 2 * model.cfg.receptive_field, model.feature_mean.shape[0])
    tmp = atomic.temp_path_for(path)
    with warnings.catch_warnings():
        # torch 2.9+ flags the TorchScript exporter as legacy; the dynamo one needs onnxscript,
        # which this project does not install. The graph (Pad, Conv, Relu, MatMul) is plain.
        warnings.simplefilter("ignore")
        torch.onnx.export(
            wrapper,
            (example,),
            str(tmp),
            dynamo=False,
            input_names=["features"],
            output_names=["probs", "progress"],
            dynamic_axes={"features": {1: "frames"}, "probs": {1: "frames"}, "progress": {1: "frames"}},
            opset_version=OPSET,
        )
    model.train(was_training)
    atomic.commit(tmp, path)
    return path


def export_run(run_dir: str | os.PathLike, name: str = MODEL_NAME) -> Path:
    """Re-export ``NAME.onnx`` of a run from its bundle."""
    tensors, meta = load_model(run_dir, name)
    return export_onnx(model_from_bundle(tensors, meta), Path(run_dir) / f"{name}.onnx")
