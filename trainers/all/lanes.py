"""The two lanes of a run (the recogniser's, the defence model's) at once, one worker each.

On a CPU the two models' training steps are small and single-threaded, so two processes use
two cores where one process uses one (``docs/training.md``: times). Each lane is a
:class:`touche.live.Job` running :func:`lane_job`; the lanes' events come back to the run
(``trainers/all/run.py``), which alone writes the run's state. Cancel reaches each worker as
a command; a trainer checkpoints the step it is on and the worker ends ``cancelled``. A
worker whose parent dies reads the end of its commands as cancel and does the same.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from touche import ToucheError
from touche.live import Cancelled as JobCancelled
from touche.live import Job, JobContext, job_target
from trainers.all.folder import RunFolder
from trainers.all.settings import Settings
from trainers.all.stages import Context, run_stage
from trainers.progress import Cancelled

TARGET = "trainers.all.lanes:lane_job"
CANCEL_WAIT_S = 120.0  # a lane asked to cancel finishes its step and checkpoints first


def job_check(ctx: JobContext) -> Callable[[], None]:
    """A stage's ``check``: the job's pause and cancel, as the trainers' :class:`Cancelled`.

    Caught by the job's state, not by class: ``python -m touche.live.worker`` runs the worker
    module as ``__main__``, so the class that ``ctx.check()`` raises is that module's own
    ``Cancelled``, not ``touche.live.Cancelled``.
    """

    def check() -> None:
        try:
            ctx.check()
        except Exception:
            if ctx.cancelled:
                raise Cancelled from None
            raise

    return check


def cancelled_job(ctx: JobContext) -> None:
    """End a job target that the trainers' :class:`Cancelled` stopped: raise the job's own
    cancel (``ctx.check()`` raises the class the worker catches; see :func:`job_check`)."""
    if ctx.cancelled:
        ctx.check()
    raise JobCancelled


def job_emit(ctx: JobContext) -> Callable[[dict[str, Any]], None]:
    def emit(event: dict[str, Any]) -> None:
        ev = dict(event)
        ctx.emit(ev.pop("type"), **ev)

    return emit


@job_target
def lane_job(ctx: JobContext, *, stages: list[str], settings: dict, run: str, results: dict) -> dict:
    """Run ``stages`` in turn (a worker process of :func:`run_lanes`)."""
    sctx = Context(Settings.from_dict(settings), RunFolder(run), dict(results), emit=job_emit(ctx), check=job_check(ctx))
    try:
        for name in stages:
            run_stage(name, sctx)
    except Cancelled:
        cancelled_job(ctx)
    return {"stages": stages}


def run_lanes(lanes: list[list[str]], ctx: Context, on_event: Callable[[dict[str, Any]], None]) -> None:
    """Each lane in a worker, all at once; their events go to ``on_event`` as they come.

    ``ctx.check()`` raising :class:`Cancelled` cancels every lane (each checkpoints) and
    re-raises once they have ended; a lane that fails stops the others, and its one-line
    message is raised as a :class:`ToucheError`.
    """
    args = {"settings": ctx.settings.to_dict(), "run": str(ctx.folder.path), "results": ctx.results}
    jobs = [Job(TARGET, {**args, "stages": lane}, name=f"{lane[0]} lane").start() for lane in lanes if lane]
    errors: list[str] = []

    def take(job: Job) -> None:
        for ev in job.poll():
            if ev["type"] == "error":
                errors.append(ev.get("message") or "a lane failed")
            elif ev["type"] in ("stage", "progress", "log"):
                on_event(ev)

    try:
        while any(j.returncode is None for j in jobs):
            for job in jobs:
                take(job)
            if errors:
                break
            ctx.check()
            time.sleep(0.05)
    finally:  # failed, cancelled, or interrupted: the others checkpoint and end; their last news is kept
        for job in jobs:
            job.cancel()
        for job in jobs:
            job.close(timeout=CANCEL_WAIT_S)
            take(job)
    if errors:
        raise ToucheError(errors[0])
    if any(j.state == "cancelled" for j in jobs):
        raise Cancelled
