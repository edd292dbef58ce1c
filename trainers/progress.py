"""Training progress as plain JSON events, and the tqdm bar that is one consumer of them.

A trainer calls ``on_progress(event)`` with a dict of JSON types only (no NaN: null instead),
so that a GUI can draw it or a worker process forward it as a JSON line:

- ``stage``: ``"gesture"`` or ``"defence"``;
- ``step``, ``steps``: the step just done and the run's last step;
- ``resumed``: whether the run went on from a checkpoint (``step`` then starts above 0);
- ``loss``: the mean training loss of the steps since the previous event (null in the first
  event, sent before the first step), and ``scalars``: the same mean of every training scalar;
- ``val``: the validation metrics, only in the event right after they were computed;
- ``elapsed_s``: seconds since the stage started (data loading included), ``steps_per_s`` over
  the steps of this session, ``eta_s``: the steps left at that rate (null until known);
- ``final``: true only in the last event, sent once the bundle is written, which adds
  ``result`` (the trainer's result dict).

Events come at the start, after every validation, at the last step, and otherwise whenever
``every_s`` seconds (default 1) have passed since the previous one. A consumer stops training
by raising :class:`Cancelled` from ``on_progress``: the loop then checkpoints the step it has
just finished (so that the same command resumes there) and lets the exception through.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from trainers.rundir import finite

ProgressCallback = Callable[[dict[str, Any]], None]


class Cancelled(Exception):
    """Raised by an ``on_progress`` consumer to stop training after a checkpoint of the current step."""


class Progress:
    """Turns a training loop's steps into events for ``on_progress`` (None: no events)."""

    def __init__(self, stage: str, on_progress: ProgressCallback | None, *, every_s: float = 1.0) -> None:
        self.stage = stage
        self.on_progress = on_progress
        self.every_s = float(every_s)
        self._t0 = time.perf_counter()
        self._t_begin = self._t0
        self._last = self._t0
        self.start = self.step = self.steps = 0
        self.resumed = False
        self._acc: dict[str, list[float]] = {}

    def begin(self, start: int, steps: int) -> None:
        """The loop starts at step ``start`` (0, or the checkpoint's step) of ``steps``."""
        self.start = self.step = int(start)
        self.steps = int(steps)
        self.resumed = start > 0
        self._t_begin = time.perf_counter()
        self._send({})

    def update(self, step: int, scalars: dict[str, float], val: dict[str, float] | None = None) -> None:
        """Step ``step`` is done with these training scalars (and this validation, if any)."""
        self.step = int(step)
        for k, v in scalars.items():
            self._acc.setdefault(k, []).append(float(v))
        now = time.perf_counter()
        if val is not None or step >= self.steps or now - self._last >= self.every_s:
            means = {k: sum(v) / len(v) for k, v in self._acc.items()}
            self._acc.clear()
            self._send({"loss": means.get("loss"), "scalars": means, **({"val": val} if val is not None else {})})

    def finish(self, result: dict[str, Any]) -> None:
        self._send({"final": True, "val": result.get("val") or {}, "result": result})

    def _send(self, fields: dict[str, Any]) -> None:
        now = time.perf_counter()
        self._last = now
        if self.on_progress is None:
            return
        done, dt = self.step - self.start, now - self._t_begin
        rate = done / dt if done and dt > 0 else None
        event = {
            "stage": self.stage,
            "step": self.step,
            "steps": self.steps,
            "resumed": self.resumed,
            "loss": None,
            "scalars": {},
            "elapsed_s": round(now - self._t0, 3),
            "steps_per_s": rate,
            "eta_s": (self.steps - self.step) / rate if rate else None,
            "final": False,
            **fields,
        }
        self.on_progress(finite(event))


class TqdmBar:
    """An ``on_progress`` consumer: a tqdm bar on stderr. Use as a context manager, so that
    the bar is closed even when training fails."""

    def __init__(self, desc: str | None = None, position: int | None = None) -> None:
        self.desc = desc
        self.position = position  # the bar's line, when several show at once
        self.bar = None

    def __call__(self, event: dict[str, Any]) -> None:
        from tqdm import tqdm

        if self.bar is None:
            self.bar = tqdm(total=event["steps"], initial=event["step"], desc=self.desc or event["stage"],
                            unit=event.get("unit", "step"), dynamic_ncols=True, position=self.position, leave=True)
        self.bar.update(event["step"] - self.bar.n)
        shown = {k: f"{v:.4g}" for k, v in list(event.get("scalars", {}).items())[:3] if v is not None}
        if shown:
            self.bar.set_postfix(shown)
        if event.get("final"):
            self.close()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def __enter__(self) -> TqdmBar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
