"""``TrainSession``: the Qt-free model of the Train page.

It holds the chosen datasets (with a summary of each), the settings, the runs folder, and
what the running ``train all`` job reports: each stage's state and progress (step, steps per
second, ETA), the training loss and validation curves, and at the end the summary that the
results card shows. Views subscribe with :meth:`subscribe` and get an event name:
``"datasets"``, ``"settings"``, ``"running"``, ``"stage"``, ``"progress"``, ``"curves"``,
``"result"``, ``"runs"``, ``"error"``.

The run is a :class:`touche.live.Job` (``trainers.all.run:train_all_job``), started by
name: this module imports neither torch nor the trainers (a contract in ``setup.cfg``), so
the window never does. The caller's timer calls :meth:`poll`. :meth:`cancel` stops the run
after a checkpoint; :meth:`resume` starts the same run folder again, which goes on from there.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from touche import ToucheError
from touche.data import Dataset
from touche.live import Job
from touche.observers import Observers
from trainers.all.folder import RunFolder, list_runs
from trainers.all.settings import PRESETS, Settings
from trainers.rundir import RunDir

TARGET = "trainers.all.run:train_all_job"
Listener = Callable[[str], None]
TRAINING = ("gesture", "defence")


@dataclass
class StageView:
    """What is known of one stage."""

    name: str
    title: str
    state: str = "waiting"  # waiting, running, done, skipped
    step: float = 0
    steps: float = 0
    unit: str = "step"
    steps_per_s: float | None = None
    eta_s: float | None = None
    seconds: float | None = None
    note: str = ""


@dataclass
class Curves:
    """One training stage's curves: the loss, and each validation figure, against the step."""

    loss: tuple[list[float], list[float]] = field(default_factory=lambda: ([], []))
    val: dict[str, tuple[list[float], list[float]]] = field(default_factory=dict)

    def add(self, step: float, loss: float | None, val: dict[str, Any] | None) -> None:
        if loss is not None:
            self.loss[0].append(float(step))
            self.loss[1].append(float(loss))
        for k, v in (val or {}).items():
            if isinstance(v, (int, float)) and v is not None:
                xs, ys = self.val.setdefault(k, ([], []))
                xs.append(float(step))
                ys.append(float(v))

    def points(self) -> int:
        return len(self.loss[0]) + sum(len(x) for x, _ in self.val.values())


def summarise_dataset(path: str | os.PathLike) -> tuple[str, str]:
    """(kind, one paragraph of what a dataset holds); a bad file raises its one-line error."""
    with Dataset.open(path) as ds:
        s = ds.summary()
    minutes = s["seconds"] / 60.0
    if s["kind"] == "gestures":
        prov = s["provenance"]
        classes = ", ".join(f"{k} {v}" for k, v in s["class_counts"].items() if v)
        return "gestures", (f"{len(s['streams'])} streams, {minutes:.1f} min, {sum(s['class_counts'].values())} gestures "
                            f"({classes}); {prov['originals']} original, {prov['augmented']} augmented")
    kinds = ", ".join(f"{v} {k}" for k, v in sorted(s["clip_kinds"].items()))
    return "mocap", f"{len(s['clips'])} clips ({kinds}), {minutes:.1f} min"


class TrainSession:
    def __init__(self, runs_folder: str | os.PathLike | None = None) -> None:
        self.gestures: str | None = None
        self.mocap: str | None = None
        self.descriptions: dict[str, str] = {}  # "gestures" / "mocap" -> the dataset's summary
        self.preset = "quick"
        self.augment = 6
        self.seed = 0
        self.device = "cpu"
        self.runs_folder = Path(runs_folder) if runs_folder else Path.cwd() / "runs"
        self.run: Path | None = None  # the run folder of the current (or last) job
        self.stages: dict[str, StageView] = {}
        self.curves: dict[str, Curves] = {m: Curves() for m in TRAINING}
        self.summary: dict[str, Any] | None = None
        self.state = "idle"  # idle, running, finished, failed, cancelled
        self.last_error = ""
        self.parallel = False
        self._job: Job | None = None
        self._observers = Observers()

    # --- observers -------------------------------------------------------------------------
    def subscribe(self, fn: Listener) -> None:
        self._observers.add(fn)

    def _emit(self, event: str) -> None:
        self._observers.notify(event)

    def _fail(self, message: str) -> None:
        self.last_error = message
        self._emit("error")

    # --- datasets and settings ----------------------------------------------------------------
    def set_dataset(self, kind: str, path: str | os.PathLike) -> bool:
        """Choose the gestures or mocap file; False (and an ``error``) when it is not one."""
        try:
            found, text = summarise_dataset(path)
            if found != kind:
                raise ToucheError(f"{path}: is a {found} dataset, not {kind}")
        except (ToucheError, OSError) as e:
            self._fail(str(e))
            return False
        setattr(self, kind, str(path))
        self.descriptions[kind] = text
        self._emit("datasets")
        return True

    def set_options(self, *, preset: str | None = None, augment: int | None = None, device: str | None = None,
                    seed: int | None = None) -> None:
        if preset is not None:
            if preset not in PRESETS:
                raise ToucheError(f"unknown preset {preset!r}; presets are {', '.join(PRESETS)}")
            self.preset = preset
        if augment is not None:
            self.augment = int(augment)
        if device is not None:
            self.device = device
        if seed is not None:
            self.seed = int(seed)
        self._emit("settings")

    def set_runs_folder(self, folder: str | os.PathLike) -> None:
        self.runs_folder = Path(folder)
        self._emit("runs")

    def settings(self) -> Settings:
        if not self.gestures or not self.mocap:
            raise ToucheError("choose a gestures file and a mocap file first")
        return Settings(gestures=self.gestures, mocap=self.mocap, preset=self.preset, augment=self.augment,
                        seed=self.seed, device=self.device)

    # --- running ---------------------------------------------------------------------------
    @property
    def running(self) -> bool:
        return self._job is not None and self._job.state == "running"

    def start(self, name: str | None = None) -> Path | None:
        """Train a new run in the runs folder (``name``: default preset and time); its folder."""
        try:
            settings = self.settings()
        except ToucheError as e:
            self._fail(str(e))
            return None
        run = self.runs_folder / (name or f"{settings.preset}-{time.strftime('%Y%m%d-%H%M%S')}")
        return self._launch(settings, run)

    def resume(self, run: str | os.PathLike | None = None) -> Path | None:
        """Go on with a run folder (default the last one) from where it stopped, with its own settings."""
        run = Path(run) if run else self.run
        if run is None:
            self._fail("no run to resume")
            return None
        try:
            settings = Settings.from_dict(RunFolder(run).state()["settings"])
        except (ToucheError, OSError, KeyError) as e:
            self._fail(f"{run}: cannot resume ({e})")
            return None
        return self._launch(settings, run)

    def _launch(self, settings: Settings, run: Path) -> Path | None:
        if self.running:
            self._fail("a training run is going on already")
            return None
        self.run, self.summary, self.last_error = run, None, ""
        self.stages, self.curves = {}, {m: Curves() for m in TRAINING}
        self._job = Job(TARGET, {"settings": settings.to_dict(), "out": str(run)}, name="train all").start()
        self.state = "running"
        self._emit("running")
        return run

    def cancel(self) -> None:
        """Stop the run; each training stage checkpoints the step it is on (resume goes on there)."""
        if self._job is not None:
            self._job.cancel()

    def close(self, timeout: float = 120.0) -> None:
        """Stop a running job and wait for it to end (keeping what it wrote)."""
        if self._job is not None:
            self._job.close(timeout=timeout)
            self.poll()

    def poll(self) -> bool:
        """Take in the job's news; True while it runs."""
        if self._job is None:
            return False
        for ev in self._job.poll():
            self._on_job_event(ev)
        return self.running

    def _on_job_event(self, ev: dict[str, Any]) -> None:
        kind = ev["type"]
        if kind == "plan":
            self._on_plan(ev)
        elif kind == "stage":
            self._on_stage(ev)
        elif kind == "progress":
            self._on_progress(ev)
        elif kind == "error":
            self.state = "failed"
            self._fail(ev.get("message", "the run failed"))
        elif kind == "cancelled":
            self.state = "cancelled"
        elif kind == "result":
            self.state = "finished"
            self.summary = RunFolder(self.run).summary() if self.run else None
            self._emit("result")
            self._emit("runs")
        elif kind == "exit":
            if self.state == "running":
                self.state = self._job.state
            self._emit("running")

    def _on_plan(self, ev: dict[str, Any]) -> None:
        self.parallel = bool(ev.get("parallel"))
        self.stages = {s: StageView(s, ev["titles"].get(s, s)) for s in ev["stages"]}
        if ev.get("sessions", 1) > 1 and self.run is not None:  # a resumed run: its curves so far
            for m in TRAINING:
                for r in RunDir(self.run / m).read_log() if (self.run / m).is_dir() else []:
                    self.curves[m].add(r["step"], r.get("loss"), r.get("val"))
            self._emit("curves")
        self._emit("stage")

    def _on_stage(self, ev: dict[str, Any]) -> None:
        st = self.stages.get(ev["stage"])
        if st is None:
            return
        if ev.get("state") == "started":
            st.state = "running"
        else:
            st.state = "skipped" if ev.get("skipped") else "done"
            st.seconds = ev.get("seconds")
            st.note = (ev.get("result") or {}).get("skipped", "")
            if st.steps:
                st.step = st.steps
        self._emit("stage")

    def _on_progress(self, ev: dict[str, Any]) -> None:
        st = self.stages.get(ev.get("stage"))
        if st is None:
            return
        st.state = "running"
        st.step, st.steps = ev.get("step", 0), ev.get("steps", 0)
        st.unit = ev.get("unit", "step")
        st.steps_per_s, st.eta_s = ev.get("steps_per_s"), ev.get("eta_s")
        self._emit("progress")
        if st.name in self.curves and not ev.get("final"):
            self.curves[st.name].add(ev["step"], ev.get("loss"), ev.get("val"))
            self._emit("curves")

    # --- what is shown ---------------------------------------------------------------------
    def runs(self) -> list[dict[str, Any]]:
        """The train-all runs of the runs folder, newest first, with their main metrics."""
        return list_runs(self.runs_folder)

    def open_run(self, run: str | os.PathLike) -> bool:
        """Show a finished run's results (the runs table's choice)."""
        try:
            summary = RunFolder(run).summary()
        except (ToucheError, OSError) as e:
            self._fail(str(e))
            return False
        if summary is None:
            self._fail(f"{run}: has not finished (no summary.json); resume it")
            return False
        self.run, self.summary = Path(run), summary
        self._emit("result")
        return True

    def report_path(self) -> Path | None:
        return RunFolder(self.run).report_path if self.run is not None and self.summary else None

    def plot_paths(self) -> dict[str, Path]:
        if not self.summary or self.run is None:
            return {}
        return {name: self.run / rel for name, rel in self.summary.get("plots", {}).items() if (self.run / rel).is_file()}
