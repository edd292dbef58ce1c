"""The defence network in torch: one architecture, one set of weights per grid point, blended.

Each frame blends the grid's parameterisations by tensor-product Catmull-Rom interpolation at
the player's blade tip (clamped to the region). Layer outputs are blended instead of weights:
``Σ_k w_k (h W_k + b_k) = h (Σ_k w_k W_k) + Σ_k w_k b_k``, as each layer is linear before its
ReLU. The output is the next frame's pose (with ``residual``: predicted as a change from the
current frame, read off the first input columns), clamped to the envelope of the training
targets. ``touche.runtime.synthesis`` runs the same maths in numpy;
``trainers/defence/export.py`` puts it (blending included) into ONNX.

Glossary: B batch, K grid points, F inputs, O outputs, J joints.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from touche.features import defence as F
from touche.runtime.bundle import load_model, save_model
from touche.runtime.synthesis import MODEL_KIND, MODEL_NAME, DefenceNetwork
from touche.skeleton import Skeleton
from trainers.defence.config import DefenceConfig


# --- Catmull-Rom in torch (same formula as touche.runtime.catmull_rom) -----------------------
def _kernel(d: torch.Tensor) -> torch.Tensor:
    a = d.abs()
    inner = 1.5 * a**3 - 2.5 * a**2 + 1.0
    outer = -0.5 * a**3 + 2.5 * a**2 - 4.0 * a + 2.0
    return torch.where(a < 1.0, inner, torch.where(a < 2.0, outer, torch.zeros_like(a)))


def _axis_weights(u: torch.Tensor, n: int) -> torch.Tensor:
    """(B, n) weights of one axis at clamped grid coordinates u (B,)."""
    j = torch.arange(n, dtype=u.dtype, device=u.device)
    w = _kernel(u[:, None] - j[None, :])
    first = torch.zeros(n, dtype=u.dtype, device=u.device)
    first[0] = 1.0
    last = torch.zeros(n, dtype=u.dtype, device=u.device)
    last[n - 1] = 1.0
    return w + _kernel(u + 1.0)[:, None] * first + _kernel(u - float(n))[:, None] * last


class _Penalty(torch.autograd.Function):
    """One layer's penalty ``reg·mean(W²) + grid_reg·n_in·mean((W - mean_k W)²)`` with its
    gradient written out, ``2/N·(reg·W + grid_reg·n_in·(W - mean_k W))`` (the mean's own
    derivative cancels: the deviations sum to 0 over k). Autograd would keep five temporaries
    of the million weights and take as long as the network's own step (``bench/bench_training.py``)."""

    @staticmethod
    def forward(ctx, W: torch.Tensor, reg: float, grid_reg: float) -> torch.Tensor:
        n = W.numel()
        flat = W.detach().reshape(-1)
        value = reg * torch.dot(flat, flat) / n
        dev = None
        if grid_reg:
            dev = W.detach() - W.detach().mean(0, keepdim=True)
            d = dev.reshape(-1)
            value = value + grid_reg * W.shape[1] * torch.dot(d, d) / n
        ctx.save_for_backward(W, dev if dev is not None else W.new_zeros(()))
        ctx.coef = (2.0 * reg / n, 2.0 * grid_reg * W.shape[1] / n)
        return value

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        W, dev = ctx.saved_tensors
        a, b = ctx.coef
        g = W.detach() * a
        if b:
            g = g.add_(dev, alpha=b)
        return grad * g, None, None


class GridBlendedMLP(nn.Module):
    """K parameterisations of one MLP, blended per example at the player's blade tip."""

    def __init__(
        self,
        n_in: int,
        n_out: int,
        hidden: tuple[int, ...],
        grid: tuple[int, int, int],
        region_lo: np.ndarray,
        region_size: np.ndarray,
        dropout: float = 0.0,
        seed: int = 0,
        blade_length: float = 1.0,
        residual: bool = False,
    ) -> None:
        super().__init__()
        self.blade_length = float(blade_length)
        self.residual = bool(residual)
        self.grid = tuple(int(n) for n in grid)
        self.n_grid = int(np.prod(self.grid))
        self.dims = [int(n_in), *(int(h) for h in hidden), int(n_out)]
        self.dropout = float(dropout)
        gen = torch.Generator().manual_seed(seed)
        for i, (a, b) in enumerate(zip(self.dims[:-1], self.dims[1:])):
            # every grid point starts from the same weights and specialises with training
            # the last layer starts small: the model starts close to "the pose stays as it is"
            w0 = torch.randn(a, b, generator=gen) * math.sqrt(2.0 / a) * (1.0 if i < len(self.dims) - 2 else 0.1)
            self.register_parameter(f"W{i}", nn.Parameter(w0.expand(self.n_grid, a, b).clone()))
            self.register_parameter(f"b{i}", nn.Parameter(torch.zeros(self.n_grid, b)))
        self.register_buffer("region_lo", torch.as_tensor(np.asarray(region_lo), dtype=torch.float32))
        self.register_buffer("region_size", torch.as_tensor(np.asarray(region_size), dtype=torch.float32))
        self.register_buffer("grid_max", torch.tensor([n - 1.0 for n in self.grid]), persistent=False)
        self.register_buffer("x_mean", torch.zeros(n_in))
        self.register_buffer("x_std", torch.ones(n_in))
        self.register_buffer("y_mean", torch.zeros(n_out))
        self.register_buffer("y_std", torch.ones(n_out))
        # the envelope of the training targets (with a margin): raw outputs are clamped to it
        self.register_buffer("y_lo", torch.full((n_out,), -1e3))
        self.register_buffer("y_hi", torch.full((n_out,), 1e3))

    @property
    def n_layers(self) -> int:
        return len(self.dims) - 1

    def weights(self) -> list[tuple[torch.Tensor, torch.Tensor]]:
        return [(getattr(self, f"W{i}"), getattr(self, f"b{i}")) for i in range(self.n_layers)]

    def grid_weights(self, tip: torch.Tensor) -> torch.Tensor:
        """(B, K) tensor-product Catmull-Rom weights at the tips (B, 3), clamped to the region."""
        n1 = self.grid_max
        u = (tip - self.region_lo) / self.region_size * n1
        u = torch.minimum(torch.maximum(u, torch.zeros_like(u)), n1)
        wx = _axis_weights(u[:, 0], self.grid[0])
        wy = _axis_weights(u[:, 1], self.grid[1])
        wz = _axis_weights(u[:, 2], self.grid[2])
        w = wx[:, :, None, None] * wy[:, None, :, None] * wz[:, None, None, :]
        return w.reshape(tip.shape[0], self.n_grid)

    def forward_normalised(self, z: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        """(B, O) normalised outputs of normalised inputs z (B, F) and grid weights w (B, K)."""
        h = z
        for i, (W, b) in enumerate(self.weights()):
            if i > 0 and self.dropout > 0:
                h = nn.functional.dropout(h, self.dropout, self.training)
            k, n_in, n_out = W.shape
            y = (h @ W.permute(1, 0, 2).reshape(n_in, k * n_out)).reshape(-1, k, n_out) + b  # (B, K, out)
            h = torch.bmm(w[:, None, :], y)[:, 0]  # (B, out): blended over the grid
            if i < self.n_layers - 1:
                h = torch.relu(h)
        return h

    def forward(self, x: torch.Tensor, tip: torch.Tensor) -> torch.Tensor:
        """(B, O) raw outputs of raw features x (B, F) and the player's blade tips (B, 3).

        A residual model predicts the change from the current frame, whose encoding is the
        first O input columns (``features.defence.residual_base``).
        """
        z = (x - self.x_mean) / self.x_std
        y = self.forward_normalised(z, self.grid_weights(tip)) * self.y_std + self.y_mean
        if self.residual:
            y = y + x[:, : self.dims[-1]]
        return torch.minimum(torch.maximum(y, self.y_lo), self.y_hi)

    def set_normalisation(self, x_norm: F.Normalisation, y_norm: F.Normalisation) -> None:
        for name, v in (("x_mean", x_norm.mean), ("x_std", x_norm.std), ("y_mean", y_norm.mean), ("y_std", y_norm.std)):
            getattr(self, name).copy_(torch.as_tensor(np.asarray(v), dtype=torch.float32))

    def set_envelope(self, y: np.ndarray, margin: float = 0.1) -> None:
        """Clamp outputs to the targets' range widened by ``margin`` of it (and 2 cm)."""
        lo, hi = np.min(y, axis=0), np.max(y, axis=0)
        pad = margin * (hi - lo) + 0.02
        self.y_lo.copy_(torch.as_tensor(lo - pad, dtype=torch.float32))
        self.y_hi.copy_(torch.as_tensor(hi + pad, dtype=torch.float32))

    def penalties(self, reg: float, grid_reg: float) -> torch.Tensor:
        """``reg`` × the mean squared weight, plus ``grid_reg`` × the mean squared distance of each
        grid point's weights from the grid's mean (× the layer's inputs), over every layer."""
        total = torch.zeros((), device=self.W0.device)
        for W, _ in self.weights():
            total = total + _Penalty.apply(W, float(reg), float(grid_reg) if self.n_grid > 1 else 0.0)
        return total

    # --- the bundle ----------------------------------------------------------------------
    def tensors(self) -> dict[str, np.ndarray]:
        out = {}
        for i, (W, b) in enumerate(self.weights()):
            out[f"W{i}"] = W.detach().cpu().numpy().astype(np.float32)
            out[f"b{i}"] = b.detach().cpu().numpy().astype(np.float32)
        for k in ("x_mean", "x_std", "y_mean", "y_std", "y_lo", "y_hi"):
            out[k] = getattr(self, k).detach().cpu().numpy().astype(np.float32)
        return out

    def meta(self, skeleton: Skeleton, extra: dict[str, Any] | None = None) -> dict[str, Any]:
        return {
            "model": MODEL_KIND,
            "features_version": F.FEATURES_VERSION,
            "n_joints": skeleton.n_joints,
            "blade_length_m": self.blade_length,
            "residual": self.residual,
            "output": (
                "next pose = current pose (the first n_outputs input columns) + de-normalised network output"
                if self.residual
                else "next pose = de-normalised network output"
            )
            + ", clamped to [y_lo, y_hi]",
            "skeleton": {"joints": list(skeleton.joints), "parents": list(skeleton.parents), "offsets": skeleton.offsets.tolist()},
            "fps": 30.0,
            "history": list(F.HISTORY),
            "grid": {
                "shape": list(self.grid),
                "lo": self.region_lo.tolist(),
                "size": self.region_size.tolist(),
                "interpolation": "catmull-rom, tensor product, clamped to the region, end points repeated",
            },
            "layers": self.dims,
            "n_layers": self.n_layers,
            "activation": "relu",
            "n_inputs": self.dims[0],
            "n_outputs": self.dims[-1],
            "input_groups": F.input_groups(skeleton.n_joints),
            **(extra or {}),
        }

    def to_numpy(self, skeleton: Skeleton) -> DefenceNetwork:
        return DefenceNetwork(self.tensors(), self.meta(skeleton), source="model in training")


def build_model(cfg: DefenceConfig, n_joints: int, region_lo: np.ndarray, blade_length: float = 1.0) -> GridBlendedMLP:
    return GridBlendedMLP(
        F.n_inputs(n_joints), F.n_outputs(n_joints), cfg.hidden, cfg.grid, region_lo, np.asarray(cfg.region_size),
        cfg.dropout, cfg.seed, blade_length, cfg.residual,
    )


# --- the bundle -----------------------------------------------------------------------------
def save_bundle(model: GridBlendedMLP, skeleton: Skeleton, run_dir: Path, cfg: DefenceConfig, split: dict) -> Path:
    return save_model(run_dir, MODEL_NAME, model.tensors(), model.meta(skeleton, {"config": cfg.to_dict(), "split": split}))


def load_trained(run_dir: str | Path) -> GridBlendedMLP:
    """The torch model of a run's bundle (for export and parity checks)."""
    tensors, meta = load_model(run_dir, MODEL_NAME)
    cfg = meta.get("config", {})
    dims = meta["layers"]
    model = GridBlendedMLP(dims[0], dims[-1], tuple(dims[1:-1]), tuple(meta["grid"]["shape"]),
                           np.asarray(meta["grid"]["lo"]), np.asarray(meta["grid"]["size"]), float(cfg.get("dropout", 0.0)),
                           blade_length=float(meta["blade_length_m"]), residual=bool(meta.get("residual", False)))
    state = {k: torch.as_tensor(v) for k, v in tensors.items()}
    state["region_lo"], state["region_size"] = model.region_lo, model.region_size
    model.load_state_dict(state)
    model.eval()
    return model

