"""The worker process of a background job: ``python -m touche.live.worker``.

The parent writes one JSON line on the worker's stdin, the spec ``{"target": "pkg.module:func",
"args": {...}}``, then one JSON line per command (``{"cmd": "cancel"}``, ``{"cmd": "pause"}``,
``{"cmd": "set", ...}``). The worker writes one JSON line per event on its stdout:
``{"type": "started" | "progress" | "log" | "result" | "error" | "cancelled" | <the target's
own>, ...}``. Nothing is pickled: the spec, the commands and the events are JSON, and larger
results travel as files the target writes and names in its events.

A target is a function ``func(ctx: JobContext, **args)`` marked with :func:`job_target`, in a
module of this project; nothing else can be started from a spec. Whatever the target prints
goes to stderr, so the event stream stays clean.
"""

from __future__ import annotations

import collections
import importlib
import json
import os
import sys
import threading
import time
import traceback
from collections.abc import Callable
from typing import Any

from touche import ToucheError

# the project's packages: a spec may name a target only in these
TARGET_ROOTS = ("touche", "collector", "labeler", "augment", "trainers", "play", "studio")
_MARK = "__touche_job__"


class Cancelled(Exception):
    """Raised by :meth:`JobContext.check` once the job was asked to cancel."""


def job_target(fn: Callable) -> Callable:
    """Mark ``fn(ctx, **args)`` as startable from a job spec."""
    setattr(fn, _MARK, True)
    return fn


def resolve_target(name: str) -> Callable:
    module, _, func = str(name).partition(":")
    if not func or module.split(".")[0] not in TARGET_ROOTS:
        raise ToucheError(f"job target {name!r}: not a project function (module:function)")
    fn = getattr(importlib.import_module(module), func, None)
    if fn is None or not getattr(fn, _MARK, False):
        raise ToucheError(f"job target {name!r}: not marked as a job target")
    return fn


class JobContext:
    """What a target sees: events out, commands in, cancel and pause."""

    def __init__(self, events, commands=None) -> None:
        self._out = events
        self._lock = threading.Lock()
        self._commands: collections.deque[dict] = collections.deque()
        self.cancelled = False
        self.paused = False
        self._resumed = threading.Event()
        self._resumed.set()
        self._started = time.monotonic()
        if commands is not None:
            threading.Thread(target=self._read_commands, args=(commands,), daemon=True).start()

    # --- events ----------------------------------------------------------------------------
    def emit(self, type: str, **payload: Any) -> None:
        line = json.dumps({"type": type, **payload}, default=_plain)
        with self._lock:
            try:
                self._out.write(line + "\n")
                self._out.flush()
            except (BrokenPipeError, ValueError, OSError):  # the parent has gone: the work goes on unheard
                self._orphaned()

    def _orphaned(self) -> None:
        """The parent is gone: what would have gone to it goes nowhere, so the target can finish."""
        null = open(os.devnull, "w", encoding="utf-8")
        self._out = null
        os.dup2(null.fileno(), 1)
        os.dup2(null.fileno(), 2)

    def progress(self, step: float, total: float | None = None, **extra: Any) -> None:
        self.emit("progress", step=step, total=total, elapsed_s=round(time.monotonic() - self._started, 3), **extra)

    def log(self, message: str, level: str = "info") -> None:
        self.emit("log", message=str(message), level=level)

    # --- commands --------------------------------------------------------------------------
    def _read_commands(self, stream) -> None:
        for line in stream:
            try:
                cmd = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(cmd, dict) and isinstance(cmd.get("cmd"), str):
                self.command(cmd)
        with self._lock:  # stdin closed: the parent has gone
            self._orphaned()
        self.command({"cmd": "cancel", "reason": "parent gone"})

    def command(self, cmd: dict) -> None:
        name = cmd["cmd"]
        if name == "cancel":
            self.cancelled = True
            self._resumed.set()
        elif name == "pause":
            self.paused = True
            self._resumed.clear()
        elif name == "resume":
            self.paused = False
            self._resumed.set()
        self._commands.append(cmd)

    def take_commands(self) -> list[dict]:
        """Every command received since the last call (cancel, pause and resume included)."""
        out = []
        while self._commands:
            out.append(self._commands.popleft())
        return out

    def check(self) -> None:
        """A safe point of the target: wait here while paused; raise :class:`Cancelled` if asked."""
        if self.paused and not self.cancelled:
            self.emit("paused")
            self._resumed.wait()
            if not self.cancelled:
                self.emit("resumed")
        if self.cancelled:
            raise Cancelled


def _plain(o: Any) -> Any:
    """numpy scalars and arrays, paths: into JSON."""
    if hasattr(o, "tolist"):
        return o.tolist()
    if isinstance(o, os.PathLike):
        return os.fspath(o)
    raise TypeError(f"{type(o).__name__} is not JSON")


def run(spec: dict[str, Any], ctx: JobContext) -> int:
    try:
        fn = resolve_target(spec.get("target", ""))
        args = spec.get("args") or {}
        if not isinstance(args, dict):
            raise ToucheError("job spec: args must be an object")
        ctx.emit("started", pid=os.getpid(), target=spec["target"])
        result = fn(ctx, **args)
        ctx.emit("result", value=result)
        return 0
    except Cancelled:
        ctx.emit("cancelled")
        return 0
    except ToucheError as e:
        ctx.emit("error", message=str(e))
        return 2
    except Exception as e:  # reported whole: the parent shows it and logs the trace
        ctx.emit("error", message=f"{type(e).__name__}: {e}", traceback=traceback.format_exc())
        return 1


def main() -> int:
    # events get a private copy of stdout; anything the target prints goes to stderr
    events = os.fdopen(os.dup(1), "w", buffering=1, encoding="utf-8")
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    line = sys.stdin.readline()
    try:
        spec = json.loads(line)
    except json.JSONDecodeError:
        spec = None
    ctx = JobContext(events, sys.stdin)
    if not isinstance(spec, dict):
        ctx.emit("error", message="job spec: the first line on stdin must be a JSON object")
        return 2
    return run(spec, ctx)


if __name__ == "__main__":
    # run the module's importable twin, not this __main__ copy: a target's ``except Cancelled``
    # must catch the class its JobContext raises
    sys.exit(importlib.import_module("touche.live.worker").main())
