"""The shared training loop: steps, progress bar, JSON-lines log, checkpoints, resume.

A run folder holds ``log.jsonl`` (one JSON object a line: ``{"step", "loss", ...}`` for training
records, ``{"step", "val": {...}}`` for validation), ``checkpoint.safetensors`` (model and
optimiser tensors) and ``checkpoint.json`` (step, config, optimiser hyper-parameters, extra
state). Checkpoints are written atomically, so an interrupted run resumes from the last one.
Nothing is loaded with pickle.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from touche.data import atomic
from touche.runtime.bundle import read_json, write_json

CHECKPOINT = "checkpoint"


class RunDir:
    """A training run's folder."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=True)
        self.log_path = self.path / "log.jsonl"

    # --- log -----------------------------------------------------------------------------
    def log(self, record: dict[str, Any]) -> None:
        with open(self.log_path, "a", encoding="utf-8") as f:
            f.write(json.dumps(record, default=_plain) + "\n")
            f.flush()

    def read_log(self) -> list[dict[str, Any]]:
        if not self.log_path.exists():
            return []
        out = []
        for line in self.log_path.read_text(encoding="utf-8").splitlines():
            try:
                out.append(json.loads(line))
            except ValueError:
                continue  # a line cut by a kill
        return out

    def truncate_log(self, step: int) -> None:
        """Drop records after ``step`` (those of a run interrupted after its last checkpoint)."""
        records = [r for r in self.read_log() if int(r.get("step", 0)) <= step]
        tmp = atomic.temp_path_for(self.log_path)
        tmp.write_text("".join(json.dumps(r) + "\n" for r in records), encoding="utf-8")
        atomic.commit(tmp, self.log_path)

    # --- checkpoints ---------------------------------------------------------------------
    def save_checkpoint(
        self,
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
        weights = self.path / f"{CHECKPOINT}.safetensors"
        tmp = atomic.temp_path_for(weights)
        save_file(tensors, str(tmp))
        atomic.commit(tmp, weights)
        write_json(
            self.path / f"{CHECKPOINT}.json",
            {"step": int(step), "config": config, "optimizer": opt_meta, "extra": extra or {}, "time": time.time()},
        )

    def has_checkpoint(self) -> bool:
        return (self.path / f"{CHECKPOINT}.json").exists() and (self.path / f"{CHECKPOINT}.safetensors").exists()

    def checkpoint_meta(self) -> dict[str, Any]:
        return read_json(self.path / f"{CHECKPOINT}.json")

    def load_checkpoint(
        self, model: torch.nn.Module, optimizer: torch.optim.Optimizer | None = None
    ) -> tuple[int, dict[str, Any]]:
        """Restore model (and optimiser) state; returns (step, extra), or (0, {}) without one."""
        if not self.has_checkpoint():
            return 0, {}
        meta = self.checkpoint_meta()
        tensors = load_file(str(self.path / f"{CHECKPOINT}.safetensors"))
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
    desc: str = "train",
    progress: bool = True,
    grad_clip: float | None = None,
    on_step: Callable[[int, dict[str, float]], None] | None = None,
) -> dict[str, Any]:
    """Run ``steps`` optimiser steps, resuming from the run's checkpoint when there is one.

    ``next_batch(step)`` returns the batch of a step (seed it from the step for a
    reproducible resume); ``loss_fn(model, batch)`` returns (loss, scalars to log).
    Returns ``{"step": final_step, "last": last logged scalars, "val": last validation}``.
    """
    from tqdm import tqdm

    start, _extra = run.load_checkpoint(model, optimizer)
    if start:
        run.truncate_log(start)
    last: dict[str, float] = {}
    val: dict[str, float] = {}
    acc: dict[str, list[float]] = {}
    bar = tqdm(total=steps, initial=start, desc=desc, disable=not progress, unit="step", dynamic_ncols=True)
    t0 = time.perf_counter()
    step = start
    try:
        for step in range(start + 1, steps + 1):
            model.train()
            batch = next_batch(step)
            loss, scalars = loss_fn(model, batch)
            if not torch.isfinite(loss):
                raise FloatingPointError(f"loss became {loss.item()} at step {step}")
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if grad_clip:
                torch.nn.utils.clip_grad_norm_(model.parameters(), grad_clip)
            optimizer.step()
            scalars = {"loss": float(loss.detach()), **{k: float(v) for k, v in scalars.items()}}
            for k, v in scalars.items():
                acc.setdefault(k, []).append(v)
            if step % log_every == 0 or step == steps:
                last = {k: float(np.mean(v)) for k, v in acc.items()}
                acc.clear()
                run.log({"step": step, **last, "elapsed_s": round(time.perf_counter() - t0, 3)})
                bar.set_postfix({k: f"{v:.4g}" for k, v in list(last.items())[:3]})
            if evaluate is not None and eval_every and (step % eval_every == 0 or step == steps):
                model.eval()
                with torch.no_grad():
                    val = {k: float(v) for k, v in evaluate(model).items()}
                run.log({"step": step, "val": val})
            if on_step is not None:
                on_step(step, scalars)
            if step % checkpoint_every == 0 or step == steps:
                run.save_checkpoint(model, optimizer, step, config)
            bar.update(1)
    finally:
        bar.close()
    model.eval()
    return {"step": step, "last": last, "val": val}


def _plain(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")
