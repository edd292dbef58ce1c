"""A training run's folder: its JSON-lines log, its checkpoint's metadata, the resume rule.

A run folder holds ``log.jsonl`` (one JSON object a line: ``{"step", "loss", ...}`` for training
records, ``{"step", "val": {...}}`` for validation), ``checkpoint.safetensors`` (model and
optimiser tensors, written by ``trainers/loop.py``) and ``checkpoint.json`` (step, config,
optimiser hyper-parameters, extra state), beside ``config.json`` and the model bundle.

Everything here is torch-free, so that evaluation and its plots read a run without torch.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from touche import ToucheError
from touche.data import atomic
from touche.runtime.bundle import read_json

CHECKPOINT = "checkpoint"
# settings a run may change when it resumes: how long it trains, how often it reports, and
# the CPU threads (none of them changes what a step computes)
RESUMABLE = ("steps", "eval_every", "checkpoint_every", "threads")

C = TypeVar("C")


class RunDir:
    """A training run's folder."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if self.path.exists() and not self.path.is_dir():  # the data file itself, say: as train all says it
            raise ToucheError(f"{self.path}: is a file, not a run folder")
        self.path.mkdir(parents=True, exist_ok=True)
        self.log_path = self.path / "log.jsonl"
        self.weights_path = self.path / f"{CHECKPOINT}.safetensors"
        self.meta_path = self.path / f"{CHECKPOINT}.json"

    # --- log -----------------------------------------------------------------------------
    def log(self, record: dict[str, Any]) -> None:
        with open(self.log_path, "a", encoding="utf-8") as f:
            f.write(json.dumps(record, default=plain) + "\n")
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

    # --- checkpoint metadata -------------------------------------------------------------
    def has_checkpoint(self) -> bool:
        return self.meta_path.exists() and self.weights_path.exists()

    def checkpoint_meta(self) -> dict[str, Any]:
        return read_json(self.meta_path)

    def discard_training(self) -> None:
        """Start over: remove the checkpoint and the log (the bundle stays until replaced)."""
        for p in (self.meta_path, self.weights_path, self.log_path):
            p.unlink(missing_ok=True)


def resume_config(run: RunDir, cfg: C, *, resume: bool = True) -> tuple[C, bool]:
    """The config to train ``run`` with, and whether it resumes from the run's checkpoint.

    A run with a checkpoint resumes when ``cfg`` equals the config it started with, apart from
    :data:`RESUMABLE`; its steps can only grow. Another config is refused with the settings
    that differ, unless ``resume`` is false: then the checkpoint and log are discarded and the
    run starts over. ``cfg`` is a config dataclass with ``to_dict()``.
    """
    if not run.has_checkpoint():
        return cfg, False
    if not resume:
        run.discard_training()
        return cfg, False
    config = run.checkpoint_meta().get("config", {})
    saved = {k: v for k, v in config.items() if k not in RESUMABLE}
    now = {k: v for k, v in json.loads(json.dumps(cfg.to_dict())).items() if k not in RESUMABLE}
    if saved and saved != now:
        diff = sorted(k for k in set(saved) | set(now) if saved.get(k) != now.get(k))
        raise ToucheError(
            f"{run.path}: holds a run with other settings ({', '.join(diff)}); "
            "use the same settings, a new --out, or --restart to start over"
        )
    return dataclasses.replace(cfg, steps=max(int(config.get("steps", 0)), cfg.steps)), True


def plain(o: Any) -> Any:
    """``json.dumps`` default: numpy scalars as Python numbers, non-finite floats as null."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


def finite(o: Any) -> Any:
    """``o`` with plain JSON types: NaN and infinities as None (JSON has none), numpy scalars
    as Python numbers, tuples as lists."""
    if isinstance(o, np.generic):
        o = o.item()
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, dict):
        return {k: finite(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [finite(v) for v in o]
    return o
