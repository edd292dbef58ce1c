"""The recogniser's network in torch, and its bundle (``gesture.safetensors`` + ``gesture.json``).

Network (defaults = the paper): raw features (B, T, 14) are normalised inside the model, then
two causal convolutions of 100 channels, kernel 4, the first dilated by 4 (receptive field
1 + 3*4 + 3*1 = 16 frames), ReLU and dropout 0.5 after each, then two heads per frame: 9 class
logits ("none" + 8 directions) and progress (sigmoid, in [0, 1]). Sequence to sequence: any T.
With ``progress_dilations`` the progress head reads a stack of its own (``pconvs``, the same
kernel) over the same normalised features instead: a strike's progress needs more of its past
than its class does (docs/gesture-recogniser.md).
``touche.runtime.recognizer`` runs the same maths in numpy, frame by frame.
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from touche.data import CLASSES
from touche.features.gesture import FeatureNormalizer
from touche.runtime.bundle import load_model
from touche.runtime.recognizer import MODEL_NAME, EventConfig
from trainers.gesture.config import GestureConfig


class Dropout(nn.Module):
    """Dropout as ``nn.Dropout`` computes it (zero with probability p, scale the rest by
    1/(1-p); the identity in eval mode), with the mask drawn by ``torch.rand``: on a CPU,
    ``torch.dropout``'s Bernoulli draw takes ~3x as long as the rest of a recogniser layer
    (``bench/bench_training.py``)."""

    def __init__(self, p: float) -> None:
        super().__init__()
        self.p = float(p)

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        if not self.training or self.p == 0.0:
            return h
        keep = torch.rand(h.shape, device=h.device) >= self.p
        return h * keep * (1.0 / (1.0 - self.p))


class GestureNet(nn.Module):
    """(B, T, F) raw features (14, or 28 with ``feature_rates``) -> class logits (B, T, 9), progress (B, T) in [0, 1]."""

    def __init__(self, cfg: GestureConfig) -> None:
        super().__init__()
        self.cfg = cfg
        n_in = cfg.features.n_features
        self.register_buffer("feature_mean", torch.zeros(n_in))
        self.register_buffer("feature_std", torch.ones(n_in))
        self.convs = _conv_stack(cfg.dilations, cfg.channels, cfg.kernel_size, n_in)
        self.pconvs = _conv_stack(cfg.progress_dilations, cfg.progress_channels, cfg.kernel_size, n_in)
        self.drop = Dropout(cfg.dropout)
        self.pdrop = Dropout(cfg.progress_dropout)
        self.class_head = nn.Linear(cfg.channels, cfg.n_classes)
        self.progress_head = nn.Linear(cfg.progress_channels if cfg.progress_dilations else cfg.channels, 1)

    def set_normalizer(self, norm: FeatureNormalizer) -> None:
        self.feature_mean.copy_(torch.as_tensor(norm.mean, dtype=torch.float32))
        self.feature_std.copy_(torch.as_tensor(norm.std, dtype=torch.float32))

    def normalizer(self) -> FeatureNormalizer:
        return FeatureNormalizer(self.feature_mean.double().cpu().numpy().copy(), self.feature_std.double().cpu().numpy().copy())

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = ((x - self.feature_mean) / self.feature_std).transpose(1, 2)  # (B, F, T)
        h = self._run(self.convs, x, self.drop)
        hp = self._run(self.pconvs, x, self.pdrop) if len(self.pconvs) else h
        return self.class_head(h), torch.sigmoid(self.progress_head(hp)).squeeze(-1)

    @staticmethod
    def _run(convs: nn.ModuleList, h: torch.Tensor, drop: Dropout) -> torch.Tensor:
        """(B, F, T) -> (B, T, C) through one stack, causal: each layer pads the past only."""
        for conv in convs:
            h = drop(F.relu(conv(F.pad(h, ((conv.kernel_size[0] - 1) * conv.dilation[0], 0)))))
        return h.transpose(1, 2)


def _conv_stack(dilations: tuple[int, ...], channels: int, kernel: int, c_in: int) -> nn.ModuleList:
    convs = []
    for d in dilations:
        convs.append(nn.Conv1d(c_in, channels, kernel, dilation=d))
        c_in = channels
    return nn.ModuleList(convs)


def predict(model: GestureNet, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Whole-sequence probabilities (T, 9) and progress (T,) with the torch model."""
    model.eval()
    device = model.feature_mean.device
    with torch.no_grad():
        logits, prog = model(torch.from_numpy(np.asarray(x, dtype=np.float32))[None].to(device))
    return torch.softmax(logits[0].float(), -1).cpu().numpy(), prog[0].float().cpu().numpy()


# --- the bundle -----------------------------------------------------------------------------
def bundle_tensors(model: GestureNet) -> dict[str, np.ndarray]:
    return {k: v.detach().cpu().numpy().astype(np.float32) for k, v in model.state_dict().items()}


def bundle_meta(model: GestureNet, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    cfg = model.cfg
    return {
        "model": "gesture-conv1d",
        "architecture": {
            "in_features": cfg.features.n_features,
            "channels": cfg.channels,
            "kernel_size": cfg.kernel_size,
            "dilations": list(cfg.dilations),
            **({"progress_dilations": list(cfg.progress_dilations), "progress_channels": cfg.progress_channels}
               if cfg.progress_dilations else {}),
            "n_classes": cfg.n_classes,
            "receptive_field": cfg.receptive_field,
            "outputs": {"logits": "per-frame class logits (softmax = probabilities)", "progress": "sigmoid, 0..1"},
        },
        "classes": list(CLASSES),
        "fps": cfg.fps,
        "features": cfg.features.to_dict(),
        "normalization": model.normalizer().to_dict(),
        "events": asdict(EventConfig()),
        "config": cfg.to_dict(),
        **(extra or {}),
    }


def model_from_bundle(tensors: dict[str, np.ndarray], meta: dict[str, Any]) -> GestureNet:
    model = GestureNet(GestureConfig.from_dict(meta["config"]))
    model.load_state_dict({k: torch.from_numpy(np.asarray(v)) for k, v in tensors.items()})
    return model.eval()


def load_trained(run_dir) -> GestureNet:
    """The torch model of a run's bundle (for export and parity checks)."""
    return model_from_bundle(*load_model(run_dir, MODEL_NAME))
