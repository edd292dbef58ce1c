"""The stages of a ``train all`` run, each a function of a :class:`Context` returning its result.

The trainers (and torch) are imported inside the stages that need them. Two lanes hold the
stages that depend on each other: the recogniser's (augment, train, evaluate, export) and the
defence model's (train, evaluate, export); the lanes are independent, so they may run in two
processes at once (``trainers/all/lanes.py``). ``report`` comes last, after both.

Progress goes out as ``{"type": "progress", "stage": ..., "step", "steps", ...}`` (the
trainers' events, ``trainers/progress.py``, and the augmentation's frames);
``context.check()`` raises :class:`trainers.progress.Cancelled` when the run is asked to stop,
which a trainer turns into a checkpoint of the step just done.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from touche.data import Dataset
from trainers.all.folder import RunFolder, digest
from trainers.all.settings import Settings

GESTURE_LANE = ("augment", "gesture", "evaluate_gesture", "export_gesture")
DEFENCE_LANE = ("defence", "evaluate_defence", "export_defence")
LANES = (GESTURE_LANE, DEFENCE_LANE)
STAGES = (*GESTURE_LANE, *DEFENCE_LANE, "report")
TRAINING = ("gesture", "defence")  # the stages every rank runs under torchrun
TITLES = {
    "augment": "Augment the gestures", "gesture": "Train the recogniser", "defence": "Train the defence model",
    "evaluate_gesture": "Evaluate the recogniser", "evaluate_defence": "Evaluate the defence model",
    "export_gesture": "Export the recogniser (ONNX)", "export_defence": "Export the defence model (ONNX)",
    "report": "Write the summary and report",
}


@dataclass
class Context:
    settings: Settings
    folder: RunFolder
    results: dict[str, dict[str, Any]] = field(default_factory=dict)  # of the stages done
    emit: Callable[[dict[str, Any]], None] = lambda event: None
    check: Callable[[], None] = lambda: None

    def on_progress(self, event: dict[str, Any]) -> None:
        """A trainer's ``on_progress``: forward the event, then stop here if asked to."""
        self.emit({"type": "progress", **event})
        self.check()

    def gestures_data(self) -> str:
        """The gestures file the recogniser trains on (augmented, or the input)."""
        return self.results.get("augment", {}).get("gestures") or self.settings.gestures


def _dist(ctx: Context):
    from trainers.distributed import setup

    return setup(ctx.settings.device)


# --- the recogniser's lane -------------------------------------------------------------------
def augment(ctx: Context) -> dict[str, Any]:
    s = ctx.settings
    with Dataset.open(s.gestures, kind="gestures") as ds:
        names = ds.names()
        copies = sum(1 for n in names if ds.info(n).get("augmented_from"))
        total = sum(ds.n_frames(n) for n in names) * (s.augment + 1)
    if s.augment == 0 or copies:
        why = "--augment 0" if s.augment == 0 else f"the file already holds {copies} augmented copies"
        return {"skipped": why, "gestures": s.gestures}
    from augment import augment_file

    out = ctx.folder.augmented(s.augment)
    out.parent.mkdir(parents=True, exist_ok=True)
    done = [0]

    def progress(frames: int) -> None:
        done[0] += frames
        ctx.emit({"type": "progress", "stage": "augment", "step": done[0], "steps": total, "unit": "frames"})
        ctx.check()

    report = augment_file(s.gestures, out, factor=s.augment, seed=s.seed, overwrite=True, progress=progress)
    return {"gestures": str(out), "data": digest(out), **report}


def train_gesture(ctx: Context) -> dict[str, Any]:
    from trainers.gesture.config import preset_config
    from trainers.gesture.train import train

    cfg = preset_config(ctx.settings.preset, seed=ctx.settings.seed)
    return train(cfg, ctx.gestures_data(), ctx.folder.model_dir("gesture"), on_progress=ctx.on_progress,
                 threads=ctx.settings.lane_threads(), dist=_dist(ctx))


def evaluate_gesture(ctx: Context) -> dict[str, Any]:
    from trainers.gesture.evaluate import evaluate_run, write_report
    from trainers.gesture.plots import write_plots
    from trainers.threads import blas_threads

    run = ctx.folder.model_dir("gesture")
    with blas_threads(ctx.settings.lane_threads()):
        report = evaluate_run(run, ctx.gestures_data())
    write_report(report, ctx.folder.report_json("gesture"))
    plots = write_plots(report, run, ctx.folder.plots_dir("gesture"))
    ev = report["events"]
    return {"report": str(ctx.folder.report_json("gesture")), "plots": [str(p) for p in plots], "data": report.get("data"),
            "frame_accuracy": report["frame_accuracy"], "mid_accuracy": report["mid_accuracy"],
            "progress_mae": report["progress_mae"], "event_f1": ev["f1"], "event_precision": ev["precision"],
            "event_recall": ev["recall"], "median_latency_ms": ev["median_latency_ms"], "false_per_minute": ev["false_per_minute"]}


def export_gesture(ctx: Context) -> dict[str, Any]:
    from trainers.gesture.export import export_run

    return {"onnx": str(export_run(ctx.folder.model_dir("gesture")))}


# --- the defence model's lane ------------------------------------------------------------------
def train_defence(ctx: Context) -> dict[str, Any]:
    from trainers.defence.config import preset_config
    from trainers.defence.train import train

    cfg = preset_config(ctx.settings.preset, seed=ctx.settings.seed)
    return train(cfg, ctx.settings.mocap, ctx.folder.model_dir("defence"), on_progress=ctx.on_progress,
                 threads=ctx.settings.lane_threads(), dist=_dist(ctx))


def evaluate_defence(ctx: Context) -> dict[str, Any]:
    from trainers.defence.evaluate import evaluate_run
    from trainers.threads import blas_threads

    out = ctx.folder.report_json("defence")
    with blas_threads(ctx.settings.lane_threads()):
        r = evaluate_run(ctx.folder.model_dir("defence"), ctx.settings.mocap, out, ctx.folder.plots_dir("defence"))
    pd = r["pose_difference"]
    return {"report": str(out), "plots": sorted(str(p) for p in ctx.folder.plots_dir("defence").glob("*.png")),
            "pose_difference_mean": pd["mean"], "pose_difference_median": pd["median"], "pose_difference_std": pd["std"],
            "n_frames": pd["n_frames"], "n_clips": r["n_clips"], "mpjpe_m": r["mpjpe_m"],
            "blade_contact_rate": r["blade_contact_rate"], "blade_contact_rate_at_contact": r.get("blade_contact_rate_at_contact"),
            "sword_share": r["per_bone_share"].get("sword"), "stable": r["stability"]["stable"],
            "baseline_hold_first_pose": r["baseline_hold_first_pose"]["mean"]}


def export_defence(ctx: Context) -> dict[str, Any]:
    from trainers.defence.export import export_run

    return {"onnx": str(export_run(ctx.folder.model_dir("defence")))}


def report(ctx: Context) -> dict[str, Any]:
    from trainers.all.report import write_report

    return write_report(ctx.folder, ctx.results)


RUN: dict[str, Callable[[Context], dict[str, Any]]] = {
    "augment": augment, "gesture": train_gesture, "evaluate_gesture": evaluate_gesture, "export_gesture": export_gesture,
    "defence": train_defence, "evaluate_defence": evaluate_defence, "export_defence": export_defence, "report": report,
}


def run_stage(name: str, ctx: Context) -> dict[str, Any]:
    """Run one stage, with ``stage`` events before and after; returns its record for ``run.json``."""
    ctx.check()
    ctx.emit({"type": "stage", "stage": name, "state": "started", "title": TITLES[name]})
    t0 = time.perf_counter()
    result = RUN[name](ctx)
    record = {"state": "done", "seconds": round(time.perf_counter() - t0, 1), "finished": time.time(), "result": result}
    ctx.results[name] = result
    ctx.emit({"type": "stage", "stage": name, **record})
    return record
