"""Training of the defence model: ``train(cfg, data_path, run_dir)`` writes the bundle.

Adam on the sum of squared differences of the normalised output vector, plus an L2 penalty
(``reg``) and a pull of every grid point's weights towards the grid's mean (``grid_reg``).
Each batch mixes noisy ground-truth examples with states of the model's own short rollouts
(``trainers/defence/data.py``). The ONNX export is a separate step
(``trainers/defence/export.py``), run by the command afterwards.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from touche.data import MocapClip
from touche.features import defence as F
from touche.runtime.bundle import write_json
from touche.runtime.synthesis import MODEL_NAME
from touche.skeleton import Skeleton
from trainers.defence.config import DefenceConfig
from trainers.defence.data import ClipFrames, load_defence, perturb, place_region, rollout_states
from trainers.defence.evaluate import short_rollout_scores
from trainers.defence.model import GridBlendedMLP, build_model, save_bundle
from trainers.distributed import Dist
from trainers.loop import adam, resume_run, train_loop
from trainers.progress import Progress, ProgressCallback
from trainers.rundir import RunDir
from trainers.threads import blas_threads

STAGE = "defence"
N_VAL = 2000  # held-out examples of the one-step validation loss


@dataclass
class Fitted:
    """The model fitted to the training examples, and the statistics that batches are normalised by."""

    model: GridBlendedMLP
    x_norm: F.Normalisation
    y_norm: F.Normalisation
    residual: bool  # the network predicts the change from the first n_out input columns
    n_out: int
    device: torch.device = field(default_factory=lambda: torch.device("cpu"))

    def inputs(self, x: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(self.x_norm.apply(x), dtype=torch.float32, device=self.device)

    def targets(self, x: np.ndarray, y: np.ndarray) -> torch.Tensor:
        y = self.y_norm.apply(y - (x[:, : self.n_out] if self.residual else 0.0))
        return torch.as_tensor(y, dtype=torch.float32, device=self.device)

    def tips(self, tips: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(tips, dtype=torch.float32, device=self.device)


def fit_model(cfg: DefenceConfig, skeleton: Skeleton, data: ClipFrames, device: torch.device | None = None) -> Fitted:
    """A new model with its normalisation, region and envelope fitted to the training examples."""
    all_train = np.arange(len(data))
    x_clean = data.features_of(all_train, data.state(all_train))
    x_norm = F.Normalisation.fit(x_clean)
    y_train = data.targets(all_train)
    n_out = y_train.shape[1]
    y_norm = F.Normalisation.fit(y_train)
    if cfg.residual:
        # centred on the mean change from the current frame but scaled like the targets
        # themselves: scaled by the tiny frame-to-frame changes, the fed-back noise dominates
        y_norm = F.Normalisation((y_train - x_clean[:, :n_out]).mean(axis=0).astype(np.float32), y_norm.std)
    region_lo = place_region(cfg, data.tips(all_train))
    blade_length = float(np.median(np.linalg.norm(data.sword[:, 0] - data.sword[:, 1], axis=-1)))
    model = build_model(cfg, skeleton.n_joints, region_lo, blade_length)
    model.set_normalisation(x_norm, y_norm)
    model.set_envelope(y_train)
    device = device or torch.device("cpu")
    return Fitted(model.to(device), x_norm, y_norm, cfg.residual, n_out, device)


def _cosine(lr0: float, lr1: float, step: int, steps: int) -> float:
    x = min(max(step / max(steps, 1), 0.0), 1.0)
    return lr1 + 0.5 * (lr0 - lr1) * (1.0 + math.cos(math.pi * x))


class Batches:
    """``next_batch(step)``: noisy ground-truth examples, plus (``rollout_share``) states of the
    model's own rollouts, remade every ``rollout_every`` steps. Normalised, as torch tensors.

    ``rows``: the rows of the global batch this process computes (under torchrun; default
    all). Every rank draws the whole batch (a few milliseconds) and keeps its rows, so the
    global batch is the one a single process draws; every rank makes the same rollouts."""

    def __init__(self, cfg: DefenceConfig, data: ClipFrames, fitted: Fitted, skeleton: Skeleton, opt: torch.optim.Optimizer,
                 rows: np.ndarray | None = None) -> None:
        self.cfg, self.data, self.fitted, self.skeleton, self.opt = cfg, data, fitted, skeleton, opt
        self.rows = rows
        self.idx, self.states, self.made_at = np.zeros(0, int), {}, -1
        self.n_roll = int(round(cfg.batch * cfg.rollout_share)) if cfg.rollout_every else 0

    def __call__(self, step: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        cfg, data = self.cfg, self.data
        rng = np.random.default_rng([cfg.seed, step])
        if cfg.lr_final is not None:  # called once per step, before its optimiser step
            for g in self.opt.param_groups:
                g["lr"] = _cosine(cfg.lr, cfg.lr_final, step, cfg.steps)
        if cfg.rollout_every and (step % cfg.rollout_every == 0 or self.made_at < 0):
            # (this leaves the model in eval mode for the step: no dropout on rollout steps)
            self.fitted.model.eval()
            with torch.no_grad():
                net = self.fitted.model.to_numpy(self.skeleton)
            self.idx, self.states = rollout_states(net, data, cfg, rng)
            self.made_at = step
        n_gt = cfg.batch - (self.n_roll if len(self.idx) else 0)
        i = rng.integers(0, len(data), size=n_gt)
        x = data.features_of(i, perturb(data.state(i), cfg, rng))
        y, tips = data.targets(i), data.tips(i)
        if n_gt < cfg.batch:
            j = rng.integers(0, len(self.idx), size=cfg.batch - n_gt)
            ei = self.idx[j]
            st = {k: v[j] for k, v in self.states.items()}
            x = np.concatenate([x, data.features_of(ei, st)])
            y = np.concatenate([y, data.targets(ei)])
            tips = np.concatenate([tips, data.tips(ei)])
        if self.rows is not None:
            x, y, tips = x[self.rows], y[self.rows], tips[self.rows]
        return self.fitted.inputs(x), self.fitted.tips(tips), self.fitted.targets(x, y)


class TrainForward(torch.nn.Module):
    """What a training step computes, as one module's ``forward`` (so that DistributedDataParallel,
    which hooks ``forward``, sees it): normalised outputs (B, O) and the weight penalties."""

    def __init__(self, model: GridBlendedMLP, cfg: DefenceConfig) -> None:
        super().__init__()
        self.model, self.reg, self.grid_reg = model, cfg.reg, cfg.grid_reg

    def forward(self, z: torch.Tensor, tips: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        m = self.model
        return m.forward_normalised(z, m.grid_weights(tips)), m.penalties(self.reg, self.grid_reg)


def make_loss(cfg: DefenceConfig):
    def loss_fn(net: TrainForward, batch):
        z, tips, yz = batch
        pred, pen = net(z, tips)
        sse = (pred.float() - yz).pow(2).sum(1).mean()
        return sse + pen, {"sse": float(sse.detach()), "penalty": float(pen.detach())}

    return loss_fn


def make_validation(cfg: DefenceConfig, fitted: Fitted, test: ClipFrames, skeleton: Skeleton, clips: list[MocapClip]):
    """One-step loss on up to :data:`N_VAL` held-out examples, and 3 s rollouts of held-out clips."""
    val_idx = np.random.default_rng(cfg.seed + 1).permutation(len(test))[:N_VAL]
    xv = test.features_of(val_idx, test.state(val_idx))
    zv, yv = fitted.inputs(xv), fitted.targets(xv, test.targets(val_idx))
    tv = fitted.tips(test.tips(val_idx))

    def evaluate(m: GridBlendedMLP) -> dict[str, float]:
        sse = (m.forward_normalised(zv, m.grid_weights(tv)) - yv).pow(2).sum(1).mean()
        return {"sse": float(sse), **short_rollout_scores(m.to_numpy(skeleton), skeleton, clips)}

    return evaluate


def train(
    cfg: DefenceConfig,
    data_path: str | os.PathLike,
    run_dir: str | os.PathLike,
    *,
    on_progress: ProgressCallback | None = None,
    resume: bool = True,
    threads: int | None = None,
    dist: Dist | None = None,
) -> dict[str, Any]:
    """Train (or resume) on the defence clips of a mocap file; writes the bundle into ``run_dir``.

    Returns a JSON-able summary: ``stage``, ``steps`` (the last step trained), ``resumed``,
    ``val`` (the last validation), ``last`` (the last logged training scalars), ``seconds``,
    ``split``, ``train_frames``, ``test_frames``. ``dist`` (default: one CPU process) gives
    the device and, under torchrun, this process's rank: only rank 0 writes.
    """
    if threads:
        torch.set_num_threads(max(1, int(threads)))
    with blas_threads(torch.get_num_threads()):
        return _train(cfg, data_path, RunDir(run_dir), on_progress, resume, dist or Dist())


def _train(cfg: DefenceConfig, data_path, run: RunDir, on_progress, resume: bool, dist: Dist) -> dict[str, Any]:
    t_start = time.perf_counter()
    progress = Progress(STAGE, on_progress)
    cfg, resumed = resume_run(run, cfg, resume, dist)
    torch.manual_seed(cfg.seed)
    skeleton, clips, split = load_defence(data_path, cfg.seed)
    train_data, test_data = ClipFrames.of(clips["train"]), ClipFrames.of(clips["test"])
    fitted = fit_model(cfg, skeleton, train_data, dist.device)
    model = fitted.model
    frames = {"train_frames": int(train_data.pos.shape[0]), "test_frames": int(test_data.pos.shape[0])}
    if dist.main:
        write_json(run.path / "config.json",
                   {"model": MODEL_NAME, "mocap": str(data_path), "config": cfg.to_dict(), "split": split, **frames})
    opt = adam(model.parameters(), cfg.lr)
    rows = dist.shard(cfg.batch) if dist.distributed else None
    result = train_loop(
        model, opt, steps=cfg.steps, next_batch=Batches(cfg, train_data, fitted, skeleton, opt, rows),
        loss_fn=make_loss(cfg), run=run, config=cfg.to_dict(),
        evaluate=make_validation(cfg, fitted, test_data, skeleton, clips["test"]),
        eval_every=cfg.eval_every, checkpoint_every=cfg.checkpoint_every, progress=progress,
        net=TrainForward(model, cfg), dist=dist,
    )
    summary = {
        "stage": STAGE, "steps": int(result["step"]), "resumed": resumed, "val": result["val"], "last": result["last"],
        "seconds": round(time.perf_counter() - t_start, 1), "split": split, **frames,
        **({"distributed": dist.describe()} if dist.distributed or dist.device.type != "cpu" else {}),
    }
    if dist.main:
        save_bundle(model, skeleton, run.path, cfg, split)
        progress.finish(summary)
    return summary
