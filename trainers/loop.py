"""The shared training loop: steps, JSON-lines log, progress events, checkpoints, resume.

The run folder's layout is :mod:`trainers.rundir`'s; this module adds what needs torch: the
checkpoint's tensors (``checkpoint.safetensors``: model and optimiser state, written
atomically, so an interrupted run resumes from the last one; nothing is loaded with pickle)
and the loop itself. Under torchrun (:mod:`trainers.distributed`) every rank runs the loop on
its shard of each batch, and only rank 0 logs, validates, checkpoints and reports progress;
the checkpoint holds the plain module, so a run resumes with another world size.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from touche.data import atomic
from touche.runtime.bundle import write_json
from trainers.distributed import Dist
from trainers.progress import Cancelled, Progress
from trainers.rundir import RunDir, resume_config


def adam(params, lr: float, weight_decay: float = 0.0) -> torch.optim.Adam:
    """Adam with the fused kernel (one pass over every parameter: ~3x faster on a CPU for the
    defence model's million weights; the same update up to rounding)."""
    return torch.optim.Adam(params, lr=lr, weight_decay=weight_decay, fused=True)


def resume_run(run: RunDir, cfg, resume: bool, dist: Dist):
    """:func:`~trainers.rundir.resume_config` on rank 0 first (which may discard the
    checkpoint, or refuse), then on the other ranks, which only read it."""
    if dist.main:
        out = resume_config(run, cfg, resume=resume)
    dist.barrier()
    if not dist.main:
        out = resume_config(run, cfg)
    return out


def save_checkpoint(
    run: RunDir,
    model: torch.nn.Module,
    optimizer: torch.optim.Optimizer | None,
    step: int,
    config: dict[str, Any],
    extra: dict[str, Any] | None = None,
) -> None:
    tensors = {f"model.{k}": v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    opt_meta: dict[str, Any] = {}
    if optimizer is not None:
        state = optimizer.state_dict()
        for pid, pstate in state["state"].items():
            for key, val in pstate.items():
                if torch.is_tensor(val):
                    tensors[f"optim.{pid}.{key}"] = val.detach().cpu().contiguous().clone()
                else:
                    opt_meta.setdefault("scalars", {}).setdefault(str(pid), {})[key] = val
        opt_meta["param_groups"] = state["param_groups"]
    tmp = atomic.temp_path_for(run.weights_path)
    save_file(tensors, str(tmp))
    atomic.commit(tmp, run.weights_path)
    write_json(
        run.meta_path,
        {"step": int(step), "config": config, "optimizer": opt_meta, "extra": extra or {}, "time": time.time()},
    )


def load_checkpoint(
    run: RunDir, model: torch.nn.Module, optimizer: torch.optim.Optimizer | None = None
) -> tuple[int, dict[str, Any]]:
    """Restore model (and optimiser) state; returns (step, extra), or (0, {}) without one."""
    if not run.has_checkpoint():
        return 0, {}
    meta = run.checkpoint_meta()
    tensors = load_file(str(run.weights_path), device=str(next(model.parameters()).device))
    model.load_state_dict({k[len("model."):]: v for k, v in tensors.items() if k.startswith("model.")})
    if optimizer is not None and meta.get("optimizer", {}).get("param_groups"):
        opt = meta["optimizer"]
        state: dict[int, dict[str, Any]] = {}
        for k, v in tensors.items():
            if k.startswith("optim."):
                _, pid, key = k.split(".", 2)
                state.setdefault(int(pid), {})[key] = v
        for pid, scalars in opt.get("scalars", {}).items():
            state.setdefault(int(pid), {}).update(scalars)
        optimizer.load_state_dict({"state": state, "param_groups": opt["param_groups"]})
    return int(meta["step"]), dict(meta.get("extra", {}))


def _optimiser_step(net, model, optimizer, loss_fn, batch, step: int, dist: Dist,
                    grad_clip: float | None) -> dict[str, float]:
    """One forward, backward and update; returns the step's scalars (``loss`` first)."""
    with dist.autocast():
        loss, scalars = loss_fn(net, batch)
    if not torch.isfinite(loss):
        raise FloatingPointError(f"loss became {loss.item()} at step {step}")
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    if grad_clip:
        torch.nn.utils.clip_grad_norm_(model.parameters(), grad_clip)
    optimizer.step()
    return {"loss": float(loss.detach()), **{k: float(v) for k, v in scalars.items()}}


def _validate(model: torch.nn.Module, evaluate: Callable[[torch.nn.Module], dict[str, float]], run: RunDir,
              step: int) -> dict[str, float]:
    """The validation scalars of the model in eval mode, logged."""
    model.eval()
    with torch.no_grad():
        val = {k: float(v) for k, v in evaluate(model).items()}
    run.log({"step": step, "val": val})
    return val


def _log_mean(acc: dict[str, list[float]], run: RunDir, step: int, t0: float, dist: Dist) -> dict[str, float]:
    """The scalars gathered since the last log, averaged over the whole batch (every rank's
    shard) and logged by rank 0; empties ``acc``."""
    last = dist.mean({k: float(np.mean(v)) for k, v in acc.items()})
    acc.clear()
    if dist.main:
        run.log({"step": step, **last, "elapsed_s": round(time.perf_counter() - t0, 3)})
    return last


def train_loop(
    model: torch.nn.Module,
    optimizer: torch.optim.Optimizer,
    *,
    steps: int,
    next_batch: Callable[[int], Any],
    loss_fn: Callable[[torch.nn.Module, Any], tuple[torch.Tensor, dict[str, float]]],
    run: RunDir,
    config: dict[str, Any],
    evaluate: Callable[[torch.nn.Module], dict[str, float]] | None = None,
    eval_every: int = 0,
    checkpoint_every: int = 500,
    log_every: int = 10,
    progress: Progress | None = None,
    grad_clip: float | None = None,
    on_step: Callable[[int, dict[str, float]], None] | None = None,
    net: torch.nn.Module | None = None,
    dist: Dist | None = None,
) -> dict[str, Any]:
    """Run ``steps`` optimiser steps, resuming from the run's checkpoint when there is one.

    ``next_batch(step)`` returns the batch of a step (seed it from the step for a
    reproducible resume; under torchrun, this rank's shard of it); ``loss_fn(net, batch)``
    returns (loss, scalars to log), where ``net`` is the module the loss calls (default
    ``model``; wrapped in DDP when there are several processes) and ``model`` the one that is
    checkpointed. A :class:`~trainers.progress.Cancelled` raised by the progress consumer
    stops the loop after a checkpoint of the step just finished.
    Returns ``{"step": final_step, "last": last logged scalars, "val": last validation}``.
    """
    dist = dist or Dist()
    start, _extra = load_checkpoint(run, model, optimizer)
    if start and dist.main:
        run.truncate_log(start)
    dist.barrier()  # no rank reads the log rank 0 is cutting
    net = dist.wrap(net if net is not None else model)
    if not dist.main:
        progress = None
    if progress is not None:
        progress.begin(start, steps)
    last: dict[str, float] = {}
    val: dict[str, float] = {}
    acc: dict[str, list[float]] = {}
    t0 = time.perf_counter()
    step = start
    for step in range(start + 1, steps + 1):
        net.train()
        scalars = _optimiser_step(net, model, optimizer, loss_fn, next_batch(step), step, dist, grad_clip)
        for k, v in scalars.items():
            acc.setdefault(k, []).append(v)
        if step % log_every == 0 or step == steps:
            last = _log_mean(acc, run, step, t0, dist)
        validated = dist.main and evaluate is not None and eval_every > 0 and (step % eval_every == 0 or step == steps)
        if validated:
            val = _validate(model, evaluate, run, step)
        if on_step is not None:
            on_step(step, scalars)
        saved = dist.main and (step % checkpoint_every == 0 or step == steps)
        if saved:
            save_checkpoint(run, model, optimizer, step, config)
        if progress is not None:
            try:
                progress.update(step, scalars, val if validated else None)
            except Cancelled:
                if not saved:  # the step is complete: resume from it
                    save_checkpoint(run, model, optimizer, step, config)
                raise
    model.eval()
    dist.barrier()  # the last checkpoint is written before any rank goes on
    return {"step": step, "last": last, "val": val}
