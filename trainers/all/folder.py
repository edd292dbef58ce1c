"""The folder of a ``train all`` run: its layout, its state file, and the runs of a folder.

Layout (``docs/training.md``)::

    RUN/
      run.json          settings, the inputs' hashes, each stage's state and time (resume)
      summary.json      the results: metrics beside the paper's, data, settings, times
      report.html       the same for people, with the Figure 3 and Figure 5 plots
      data/gestures_x6.h5   the augmented gestures (absent with --augment 0)
      gesture/          the recogniser's run folder: gesture.safetensors, gesture.json,
                        gesture.onnx, config.json, log.jsonl, checkpoint.*, report.json, plots/
      defence/          the defence model's, the same way (defence.*, ..., plots/)

Each model's sub-folder is an ordinary run folder of ``touche train MODEL``, so every command
that takes one (``touche evaluate gesture RUN/gesture ...``) takes it; the runtime's loaders
(``GestureRecognizer.load(RUN)``, ``DefenceNetwork.load(RUN)``) also find the bundles from
``RUN`` itself. Torch-free.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import time
from pathlib import Path
from typing import Any

from touche import ToucheError
from touche.runtime.bundle import read_json, write_json
from trainers.all.settings import RESUMABLE, Settings

FORMAT = "touche-train-all"
VERSION = 1
MODELS = ("gesture", "defence")


def digest(path: str | os.PathLike) -> dict[str, Any]:
    """A file's name, size and SHA-256 (what ``summary.json`` records of the data used)."""
    path = Path(path)
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return {"path": str(path.resolve()), "bytes": path.stat().st_size, "sha256": h.hexdigest()}


class RunFolder:
    """One run folder (see the module doc); nothing is written until :meth:`begin`."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self.state_path = self.path / "run.json"
        self.summary_path = self.path / "summary.json"
        self.report_path = self.path / "report.html"
        self.data_dir = self.path / "data"

    def model_dir(self, model: str) -> Path:
        return self.path / model

    def report_json(self, model: str) -> Path:
        return self.model_dir(model) / "report.json"

    def plots_dir(self, model: str) -> Path:
        return self.model_dir(model) / "plots"

    def augmented(self, factor: int) -> Path:
        return self.data_dir / f"gestures_x{factor}.h5"

    def outputs(self, settings: Settings) -> list[Path]:
        """Every file the run writes (inputs may be none of them)."""
        return [self.state_path, self.summary_path, self.report_path, self.augmented(settings.augment)]

    # --- state ---------------------------------------------------------------------------
    def exists(self) -> bool:
        return self.state_path.is_file()

    def state(self) -> dict[str, Any]:
        st = read_json(self.state_path)
        if not isinstance(st, dict) or st.get("format") != FORMAT:
            raise ToucheError(f"{self.state_path}: not the state of a train-all run")
        return st

    def summary(self) -> dict[str, Any] | None:
        return read_json(self.summary_path) if self.summary_path.is_file() else None

    def begin(self, settings: Settings, inputs: dict[str, dict], *, restart: bool = False) -> dict[str, Any]:
        """The state to go on from: a new one, or the folder's when it was started with the
        same settings and data (else a one-line error naming what differs)."""
        if self.path.exists() and not self.path.is_dir():
            raise ToucheError(f"{self.path}: is a file, not a run folder")
        if self.exists() and not restart:
            st = self.state()
            diff = differences(st, settings, inputs)
            if diff:
                raise ToucheError(f"{self.path}: holds a run with other settings ({', '.join(diff)}); "
                                  "use the same settings, a new --out, or --restart to start over")
            st["settings"] = settings.to_dict()  # a resumable setting (device, threads) may have changed
            st["inputs"] = inputs
            return st
        if self.path.is_dir() and any(self.path.iterdir()) and not self.exists():
            raise ToucheError(f"{self.path}: is a folder with other files in it, not a train-all run; choose a new --out")
        if restart:
            self.clear()
        return {"format": FORMAT, "version": VERSION, "settings": settings.to_dict(), "inputs": inputs, "stages": {},
                "started": time.time()}

    def clear(self) -> None:
        """Remove what a run wrote (only its own files and sub-folders)."""
        for p in (self.state_path, self.summary_path, self.report_path):
            p.unlink(missing_ok=True)
        for d in (*(self.model_dir(m) for m in MODELS), self.data_dir):
            shutil.rmtree(d, ignore_errors=True)

    def save_state(self, st: dict[str, Any]) -> None:
        self.path.mkdir(parents=True, exist_ok=True)
        st["updated"] = time.time()
        write_json(self.state_path, st)


def differences(state: dict[str, Any], settings: Settings, inputs: dict[str, dict]) -> list[str]:
    """The settings (and input files, by hash) of ``state`` that differ from these."""
    old = state.get("settings", {})
    new = settings.to_dict()
    skip = {*RESUMABLE, "gestures", "mocap"}  # the files are compared by their hash
    diff = sorted(k for k in set(old) | set(new) if k not in skip and old.get(k) != new.get(k))
    for name, d in inputs.items():
        if (state.get("inputs", {}).get(name) or {}).get("sha256") != d["sha256"]:
            diff.append(f"{name} data")
    return diff


def list_runs(folder: str | os.PathLike) -> list[dict[str, Any]]:
    """The train-all runs in ``folder`` (its sub-folders with a ``run.json``), newest first, each
    with its main figures (``None`` where a stage has not finished)."""
    rows = []
    base = Path(folder)
    if not base.is_dir():
        return rows
    for sub in sorted(p for p in base.iterdir() if (p / "run.json").is_file()):
        rf = RunFolder(sub)
        try:
            st = rf.state()
            summary = rf.summary() or {}
        except (ToucheError, OSError, ValueError):
            continue
        rows.append(run_row(rf, st, summary))
    return sorted(rows, key=lambda r: r["updated"] or 0.0, reverse=True)


def run_row(rf: RunFolder, state: dict[str, Any], summary: dict[str, Any]) -> dict[str, Any]:
    s = state.get("settings", {})
    m = summary.get("metrics", {})
    g, d = m.get("gesture", {}), m.get("defence", {})
    stages = state.get("stages", {})
    return {
        "run": str(rf.path), "name": rf.path.name, "preset": s.get("preset"), "augment": s.get("augment"),
        "seed": s.get("seed"), "finished": bool(summary), "stages_done": sum(1 for v in stages.values() if v.get("state") == "done"),
        "mid_accuracy": g.get("mid_accuracy"), "event_f1": g.get("event_f1"), "pose_difference_mean": d.get("pose_difference_mean"),
        "blade_contact_rate": d.get("blade_contact_rate"), "seconds": summary.get("seconds"), "updated": state.get("updated"),
    }
