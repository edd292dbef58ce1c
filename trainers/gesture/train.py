"""Training of the gesture recogniser: ``train(cfg, data_path, run_dir)`` writes the bundle.

Random windows of the training streams (the paper: 175 windows of 2000 frames), Adam with a
cosine-decayed learning rate, cross entropy with class weights (balance), and the progress
loss (squared error) on gesture frames only. After the last step the event settings with the
best begin-event F1 on the validation split are chosen and written into the bundle. The ONNX
export is a separate step (``trainers/gesture/export.py``), run by the command afterwards.
"""

from __future__ import annotations

import itertools
import math
import os
import time
from collections.abc import Iterator
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from touche.features.gesture import FeatureNormalizer
from touche.runtime.bundle import save_model, write_json
from touche.runtime.recognizer import MODEL_NAME, EventConfig, detect_events
from trainers.distributed import Dist
from trainers.gesture.config import GestureConfig
from trainers.gesture.data import (
    StreamData,
    WindowSampler,
    class_weights,
    load_split_streams,
    normalizer_frames,
    training_batch,
)
from trainers.gesture.evaluate import event_metrics
from trainers.gesture.model import GestureNet, bundle_meta, bundle_tensors, predict
from trainers.loop import adam, resume_run, train_loop
from trainers.progress import Progress, ProgressCallback
from trainers.rundir import RunDir
from trainers.threads import blas_threads

STAGE = "gesture"


def make_loss(weights: np.ndarray, cfg: GestureConfig, device: torch.device | None = None):
    w = torch.as_tensor(weights, dtype=torch.float32, device=device)

    def loss_fn(model: GestureNet, batch) -> tuple[torch.Tensor, dict[str, float]]:
        x, y, p, gesture, frame_w = batch
        logits, prog = model(x)
        logits, prog = logits.float(), prog.float()  # the loss in fp32 under mixed precision
        ce = weighted_cross_entropy(logits, y, w, frame_w)
        pl = ((prog - p) ** 2)[gesture].mean() if bool(gesture.any()) else prog.sum() * 0.0
        with torch.no_grad():
            valid = y >= 0
            acc = (logits.argmax(-1) == y)[valid].float().mean() if bool(valid.any()) else torch.tensor(0.0)
        return ce + cfg.progress_weight * pl, {"ce": ce.item(), "progress_mse": pl.item(), "acc": acc.item()}

    return loss_fn


def weighted_cross_entropy(logits: torch.Tensor, y: torch.Tensor, class_w: torch.Tensor, frame_w: torch.Tensor) -> torch.Tensor:
    """Cross entropy weighted by class and by frame (``data.frame_weights``), over the scored
    frames: sum(w_class * w_frame * nll) / sum(w_class * w_frame); with frame weights of 1
    this is torch's class-weighted mean."""
    valid = y >= 0
    if not bool(valid.any()):
        return logits.sum() * 0.0
    nll = F.cross_entropy(logits[valid], y[valid], reduction="none")
    wt = class_w[y[valid]] * frame_w[valid]
    return (wt * nll).sum() / wt.sum().clamp_min(1e-12)


def quick_metrics(model: GestureNet, streams: list[StreamData]) -> dict[str, float]:
    """Validation figures logged during training (the full report is ``trainers/gesture/evaluate.py``)."""
    correct = total = mid_c = mid_n = 0
    err: list[np.ndarray] = []
    for s in streams:
        probs, prog = predict(model, s.x)
        pred = probs.argmax(1)
        v = s.y >= 0
        correct += int((pred == s.y)[v].sum())
        total += int(v.sum())
        mid = (s.y > 0) & (s.p >= 0.25) & (s.p <= 0.75)
        mid_c += int((pred == s.y)[mid].sum())
        mid_n += int(mid.sum())
        err.append(np.abs(prog - s.p)[s.y > 0])
    e = np.concatenate(err) if err else np.zeros(0)
    return {
        "frame_accuracy": correct / max(total, 1),
        "mid_accuracy": mid_c / max(mid_n, 1),
        "progress_mae": float(e.mean()) if e.size else float("nan"),
    }


EVENT_GRID = {"hold_frames": (1, 2, 3, 4, 6, 8, 10, 12), "min_confidence": (0.0, 0.5, 0.7, 0.8, 0.9, 0.95, 0.98),
              "rebound_frames": (0, 45, 90)}


def event_score(metrics: dict[str, Any], cfg: GestureConfig) -> tuple[float, float]:
    """How the tuning ranks event settings: begin-event F1 less ``event_latency_cost`` per
    second of median latency (a begin is worth most when it comes early enough to react to),
    then the lower latency."""
    f1 = metrics["f1"] if np.isfinite(metrics["f1"]) else -1.0
    lat = metrics["median_latency_ms"] / 1000.0 if np.isfinite(metrics["median_latency_ms"]) else 1e6
    return f1 - cfg.event_latency_cost * lat, -lat


def grid_scores(items: list[tuple[StreamData, np.ndarray, np.ndarray]]) -> Iterator[tuple[EventConfig, dict[str, Any]]]:
    """Each setting of :data:`EVENT_GRID` with its begin-event metrics (:func:`event_metrics`)
    on ``items``: (stream, class probabilities (T, L), progress (T,)) each."""
    for values in itertools.product(*EVENT_GRID.values()):
        ec = EventConfig(**dict(zip(EVENT_GRID, values)))
        yield ec, event_metrics([(s, detect_events(probs, prog, ec)) for s, probs, prog in items])


def tune_events(model: GestureNet, streams: list[StreamData], cfg: GestureConfig) -> dict[str, Any]:
    """The event settings of :data:`EVENT_GRID` that score best on ``streams`` (:func:`event_score`).

    Virtual players (and people) show the direction in the wind-up, a few frames before the
    button marks the onset; an undebounced detector then begins just before the segment, which
    the paper's matching rule (a begin inside its segment) counts as false. After a strike the
    blade swings back (the recovery), which looks like a strike the other way: the rebound.
    """
    best: tuple[tuple[float, float], dict[str, Any], dict[str, Any]] | None = None
    for ec, m in grid_scores([(s, *predict(model, s.x)) for s in streams]):
        key = event_score(m, cfg)
        if best is None or key > best[0]:
            best = (key, asdict(ec), {k: m[k] for k in ("precision", "recall", "f1", "median_latency_ms", "false_per_minute")})
    assert best is not None
    return {"config": best[1], "metrics": best[2]}


def cosine_lr(optimizer: torch.optim.Optimizer, cfg: GestureConfig):
    """An ``on_step`` hook: after step ``s``, the rate of the next step, cosine-decayed to ``lr_min_frac``."""

    def set_lr(step: int, _scalars: dict[str, float]) -> None:
        frac = min(step / max(cfg.steps, 1), 1.0)
        scale = cfg.lr_min_frac + (1 - cfg.lr_min_frac) * 0.5 * (1 + math.cos(math.pi * frac))
        for g in optimizer.param_groups:
            g["lr"] = cfg.lr * scale

    return set_lr


def train(
    cfg: GestureConfig,
    data_path: str | os.PathLike,
    run_dir: str | os.PathLike,
    *,
    on_progress: ProgressCallback | None = None,
    resume: bool = True,
    threads: int | None = None,
    dist: Dist | None = None,
) -> dict[str, Any]:
    """Train (or resume) a recogniser on a gestures file; writes the bundle into ``run_dir``.

    Returns a JSON-able summary (also the bundle's ``training``): ``stage``, ``steps`` (the
    last step trained), ``resumed``, ``val`` (validation figures), ``last`` (the last logged
    training scalars), ``seconds``, and the data it trained on. ``dist`` (default: one CPU
    process) gives the device and, under torchrun, this process's rank: only rank 0 writes.
    """
    threads = max(1, int(threads or cfg.threads))
    torch.set_num_threads(threads)
    with blas_threads(threads):
        return _train(cfg, Path(data_path), RunDir(run_dir), on_progress, resume, dist or Dist())


def _train(cfg: GestureConfig, data: Path, run: RunDir, on_progress, resume: bool, dist: Dist) -> dict[str, Any]:
    t_start = time.perf_counter()
    progress = Progress(STAGE, on_progress)
    cfg, resumed = resume_run(run, cfg, resume, dist)
    torch.manual_seed(cfg.seed)
    splits = load_split_streams(data, cfg)
    train_streams, val = splits["train"], splits["val"] or splits["train"][:1]
    model = GestureNet(cfg)
    model.set_normalizer(FeatureNormalizer.fit(normalizer_frames(train_streams, cfg)))
    model.to(dist.device)
    weights = class_weights(train_streams, cfg.class_balance)
    optimizer = adam(model.parameters(), cfg.lr, cfg.weight_decay)
    if dist.main:
        write_json(run.path / "config.json", {"data": str(data.resolve()), **cfg.to_dict()})
    sampler = WindowSampler(train_streams, cfg)
    rows = dist.shard(cfg.batch_size)
    result = train_loop(
        model,
        optimizer,
        steps=cfg.steps,
        next_batch=lambda step: tuple(torch.from_numpy(a).to(dist.device) for a in training_batch(sampler(step, rows), step, cfg, rows)),
        loss_fn=make_loss(weights, cfg, dist.device),
        run=run,
        config=cfg.to_dict(),
        evaluate=lambda m: quick_metrics(m, val),
        eval_every=cfg.eval_every,
        checkpoint_every=cfg.checkpoint_every,
        progress=progress,
        grad_clip=cfg.grad_clip,
        on_step=cosine_lr(optimizer, cfg),
        dist=dist,
    )
    if not dist.main:  # rank 0 tunes, writes the bundle and reports
        return {"stage": STAGE, "steps": int(result["step"]), "resumed": resumed, "val": {}, "last": result["last"]}
    if not result["val"]:  # nothing left to train (the run had finished): report where it stands
        result["val"] = quick_metrics(model, val)
    events = tune_events(model, val, cfg) if cfg.tune_events else {"config": asdict(EventConfig())}
    summary = {
        "stage": STAGE,
        "data": str(data.resolve()),
        "splits": {k: [s.name for s in v] for k, v in splits.items()},
        "train_frames": int(sum(len(s.y) for s in train_streams)),
        "class_weights": [float(w) for w in weights],
        "steps": int(result["step"]),
        "resumed": resumed,
        "val": result["val"],
        "last": result["last"],
        "val_events": events.get("metrics"),
        "seconds": round(time.perf_counter() - t_start, 1),
        **({"distributed": dist.describe()} if dist.distributed or dist.device.type != "cpu" else {}),
    }
    meta = bundle_meta(model, {"training": summary})
    meta["events"] = events["config"]
    save_model(run.path, MODEL_NAME, bundle_tensors(model), meta)
    progress.finish(summary)
    return summary
