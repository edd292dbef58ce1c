"""Small job targets that exercise the job machinery itself (diagnostics and its tests)."""

from __future__ import annotations

import os
import signal
import time

from touche import ToucheError
from touche.live.worker import Cancelled, JobContext, job_target


@job_target
def count(ctx: JobContext, n: int = 10, interval_s: float = 0.01, print_too: bool = False,
          catch_cancel: bool = False) -> dict:
    """Count to ``n``, one progress event per step; honours pause and cancel between steps
    (``catch_cancel``: stop counting on cancel and report it as a result)."""
    for i in range(int(n)):
        try:
            ctx.check()
        except Cancelled:
            if not catch_cancel:
                raise
            return {"counted": i, "caught_cancel": True}
        if print_too:
            print(f"step {i}")  # goes to stderr, never into the event stream
        time.sleep(float(interval_s))
        ctx.progress(i + 1, int(n))
    return {"counted": int(n), "commands": [c["cmd"] for c in ctx.take_commands()]}


@job_target
def fail(ctx: JobContext, message: str = "this input is bad") -> None:
    """Fail the way a bad input fails: one line."""
    raise ToucheError(message)


@job_target
def die(ctx: JobContext, how: str = "segfault") -> None:
    """End the worker abruptly, as a native crash would."""
    ctx.log("about to die")
    if how == "segfault":
        os.kill(os.getpid(), signal.SIGSEGV)
    os._exit(3)
