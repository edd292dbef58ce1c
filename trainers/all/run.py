"""``train_all``: the stages of a run in order, resumed from the last finished one.

A run folder's ``run.json`` records each finished stage (its time and result) the moment it
finishes, atomically; the same call on the same folder skips those and goes on, and a
training stage that was cut short continues from its checkpoint (the trainers' own resume).
The two lanes (``trainers/all/stages.py``) run at once in two worker processes when that pays
(a CPU with two cores, one process), else one after the other here; under torchrun every rank
runs the training stages (DDP) and rank 0 alone the others.

Events (plain JSON dicts, to ``on_event``): ``plan`` (the stages, which are done, whether
the lanes run in parallel), ``stage`` (``state`` started / done, with ``seconds`` and
``result`` when done; ``skipped`` true for a stage done in an earlier session), ``progress``
(a trainer's event or the augmentation's frames, with ``stage``), ``log``.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from touche import ToucheError
from touche.live import JobContext, job_target
from trainers.all.folder import RunFolder, digest
from trainers.all.lanes import cancelled_job, job_check, job_emit, run_lanes
from trainers.all.settings import Settings
from trainers.all.stages import LANES, STAGES, TITLES, TRAINING, Context, run_stage
from trainers.progress import Cancelled

Event = Callable[[dict[str, Any]], None]


def train_all(settings: Settings, out: str | os.PathLike, *, restart: bool = False, on_event: Event | None = None,
              check: Callable[[], None] | None = None) -> dict[str, Any]:
    """Run (or resume) every stage into the run folder ``out``; returns the summary.

    ``check()`` is called between steps and stages; it stops the run by raising
    :class:`trainers.progress.Cancelled` (the training stage in hand checkpoints first).
    """
    t0 = time.perf_counter()
    emit = on_event or (lambda event: None)
    folder = RunFolder(out)
    refuse_overwrite(settings, folder)
    world = int(os.environ.get("WORLD_SIZE", "1"))
    inputs = {"gestures": digest(settings.gestures), "mocap": digest(settings.mocap)}
    if world > 1:
        return _distributed(settings, folder, inputs, restart, emit, check, t0)
    state = folder.begin(settings, inputs, restart=restart)
    state["sessions"] = int(state.get("sessions", 0)) + 1
    folder.save_state(state)
    ctx = Context(settings, folder, done_results(state), check=check or (lambda: None))
    ctx.emit = recorder(folder, state, ctx, emit)
    lanes = [[s for s in lane if s not in ctx.results] for lane in LANES]
    parallel = settings.runs_parallel() and all(lanes)
    _plan(emit, folder, state, parallel)
    if parallel:
        run_lanes(lanes, ctx, ctx.emit)
    else:
        for name in (s for lane in lanes for s in lane):
            run_stage(name, ctx)
    if any(lanes) or "report" not in ctx.results:  # something ran: the summary is rewritten
        add_wall_time(folder, state, time.perf_counter() - t0)
        run_stage("report", ctx)
    return folder.summary() or {}


def add_wall_time(folder: RunFolder, state: dict[str, Any], seconds: float) -> None:
    """Add this session's wall time (a killed session's is lost: its stages' times remain)."""
    state["wall_s"] = round(float(state.get("wall_s", 0.0)) + seconds, 1)
    folder.save_state(state)


def refuse_overwrite(settings: Settings, folder: RunFolder) -> None:
    """Outputs never over inputs: neither data file may be (or lie inside) what the run writes."""
    written = [p.resolve() for p in folder.outputs(settings)]
    owned = [d.resolve() for d in (folder.data_dir, folder.model_dir("gesture"), folder.model_dir("defence"))]
    for name in ("gestures", "mocap"):
        p = Path(getattr(settings, name)).resolve()
        if p in written or any(d == p or d in p.parents for d in owned):
            raise ToucheError(f"{getattr(settings, name)}: is a file this run writes (--out {folder.path}); "
                              "give the data from outside the run folder")


def done_results(state: dict[str, Any]) -> dict[str, dict]:
    return {k: v.get("result", {}) for k, v in state.get("stages", {}).items() if v.get("state") == "done"}


def recorder(folder: RunFolder, state: dict[str, Any], ctx: Context, emit: Event) -> Event:
    """An ``emit`` that also records every finished stage in ``run.json`` before passing it on."""

    def on_event(event: dict[str, Any]) -> None:
        if event.get("type") == "stage" and event.get("state") == "done":
            record = {k: event[k] for k in ("state", "seconds", "finished", "result")}
            state["stages"][event["stage"]] = record
            ctx.results[event["stage"]] = record["result"]
            folder.save_state(state)
        emit(event)

    return on_event


def _plan(emit: Event, folder: RunFolder, state: dict[str, Any], parallel: bool) -> None:
    done = state.get("stages", {})
    emit({"type": "plan", "run": str(folder.path), "stages": list(STAGES), "titles": TITLES, "lanes": [list(x) for x in LANES],
          "done": [s for s in STAGES if s in done], "parallel": parallel, "sessions": state.get("sessions", 1)})
    for name in (s for s in STAGES if s in done):
        emit({"type": "stage", "stage": name, "skipped": True, **done[name]})


def _distributed(settings: Settings, folder: RunFolder, inputs: dict, restart: bool, emit: Event,
                 check: Callable[[], None] | None, t0: float) -> dict[str, Any]:
    """Under torchrun: rank 0 keeps the state and runs every stage but training alone; every
    rank trains. The others learn what is done from rank 0 before each stage."""
    from trainers.distributed import setup

    dist = setup(settings.device)
    state = None
    if dist.main:
        state = folder.begin(settings, inputs, restart=restart)
        state["sessions"] = int(state.get("sessions", 0)) + 1
        folder.save_state(state)
    state = dist.broadcast(state)
    ctx = Context(settings, folder, done_results(state), check=check or (lambda: None))
    ctx.emit = recorder(folder, state, ctx, emit) if dist.main else (lambda event: None)
    if dist.main:
        _plan(emit, folder, state, parallel=False)
    for name in (s for lane in LANES for s in lane if s not in ctx.results):
        if name in TRAINING or dist.main:
            run_stage(name, ctx)
        ctx.results = dist.broadcast(ctx.results)  # what rank 0 found (the augmented file) for the others
    if dist.main:
        add_wall_time(folder, state, time.perf_counter() - t0)
        run_stage("report", ctx)
    dist.barrier()
    return (folder.summary() or {}) if dist.main else {}


@job_target
def train_all_job(ctx: JobContext, *, settings: dict, out: str, restart: bool = False) -> dict:
    """``train all`` as a background job (the Train page): the events as job events."""
    t0 = time.perf_counter()
    try:
        summary = train_all(Settings.from_dict(settings), out, restart=restart, on_event=job_emit(ctx), check=job_check(ctx))
    except Cancelled:
        cancelled_job(ctx)
    return {"run": out, "summary": str(RunFolder(out).summary_path), "metrics": summary.get("metrics", {}),
            "seconds": round(time.perf_counter() - t0, 1)}
