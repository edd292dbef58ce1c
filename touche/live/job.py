"""The model-side handle of a background job: start a worker, read its events, send commands.

:class:`Job` starts ``python -m touche.live.worker`` (a plain subprocess: nothing pickled, the
application's ``__main__`` never re-imported), hands it the JSON spec, and collects the JSON-line
events it writes in a reader thread. A view, or any Qt-free model, calls :meth:`Job.poll` from
its own timer: the new events come back and go to the subscribers, on the caller's thread. A
worker that dies without a word (a native crash, ``kill -9``) is reported as an ``error`` event
with its exit status and the end of its stderr. Dropping the handle without :meth:`close`
cancels the worker, gives it a moment to finish its files, then kills it.
"""

from __future__ import annotations

import collections
import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
import weakref
from collections.abc import Callable
from pathlib import Path
from typing import Any

from touche import ToucheError
from touche.observers import Observers

Listener = Callable[[dict[str, Any]], None]
_ROOT = str(Path(__file__).resolve().parents[2])  # the project, for the worker's imports
FINAL = ("finished", "failed", "cancelled")


class JobError(ToucheError):
    pass


class Job:
    """One run of a job target; ``state`` is idle, running, finished, failed or cancelled."""

    def __init__(self, target: str, args: dict[str, Any] | None = None, *, name: str = "",
                 env: dict[str, str] | None = None) -> None:
        self.target = target
        self.args = dict(args or {})
        self.name = name or target.rpartition(":")[2]
        self.env = dict(env or {})
        self.state = "idle"
        self.result: Any = None
        self.error = ""
        self.returncode: int | None = None
        self._proc: subprocess.Popen | None = None
        self._events: queue.Queue = queue.Queue()
        self._stderr: collections.deque[str] = collections.deque(maxlen=40)
        self._observers = Observers()
        self._finalizer: weakref.finalize | None = None
        self._cancel_asked = False
        self._eof = False
        self._exited_at = 0.0
        self._pending: list[dict[str, Any]] = []  # drained by wait(), not yet polled
        self._threads: list[threading.Thread] = []

    # --- observers -------------------------------------------------------------------------
    def subscribe(self, fn: Listener) -> None:
        self._observers.add(fn)

    def unsubscribe(self, fn: Listener) -> None:
        self._observers.remove(fn)

    # --- running ---------------------------------------------------------------------------
    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid

    @property
    def running(self) -> bool:
        """The worker process is alive (it may have reported its end already)."""
        return self._proc is not None and self._proc.poll() is None

    def start(self) -> Job:
        if self._proc is not None:
            raise JobError(f"job {self.name} was started already")
        env = {**os.environ, **self.env}
        env["PYTHONPATH"] = _ROOT + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "touche.live.worker"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True, encoding="utf-8", errors="replace", env=env, bufsize=1,
        )
        self._proc.stdin.write(json.dumps({"target": self.target, "args": self.args}) + "\n")
        self._proc.stdin.flush()
        self.state = "running"
        self._threads = [threading.Thread(target=_pump, args=(stream, sink), daemon=True)
                         for stream, sink in ((self._proc.stdout, self._events), (self._proc.stderr, self._stderr))]
        for t in self._threads:
            t.start()
        self._finalizer = weakref.finalize(self, _reap, self._proc)
        return self

    def send(self, cmd: str, **payload: Any) -> bool:
        """Send a command; False when the worker is not there to take it."""
        if not self.running:
            return False
        try:
            self._proc.stdin.write(json.dumps({"cmd": cmd, **payload}) + "\n")
            self._proc.stdin.flush()
        except (BrokenPipeError, OSError, ValueError):
            return False
        return True

    def pause(self) -> bool:
        return self.send("pause")

    def resume(self) -> bool:
        return self.send("resume")

    def cancel(self) -> bool:
        self._cancel_asked = True
        return self.send("cancel")

    def poll(self) -> list[dict[str, Any]]:
        """The events that arrived since the last call, after the subscribers have seen them."""
        out, self._pending = self._pending + self._drain(block=False), []
        if self._proc is not None and self.returncode is None and self._proc.poll() is not None:
            # the worker has gone; its last lines may still be in the reader thread: end once
            # they are in (never block the caller's thread waiting for them)
            self._exited_at = self._exited_at or time.monotonic()
            if self._eof or time.monotonic() - self._exited_at > 2.0:
                out += self._ended()
        for ev in out:
            self._observers.notify(ev)
        return out

    def _drain(self, *, block: bool) -> list[dict[str, Any]]:
        out = []
        while not self._eof:
            try:
                ev = self._events.get(timeout=1.0) if block else self._events.get_nowait()
            except queue.Empty:
                break
            if ev is _EOF:
                self._eof = True
                break
            self._note(ev)
            out.append(ev)
        return out

    def _note(self, ev: dict[str, Any]) -> None:
        kind = ev.get("type")
        if kind == "result":
            self.result, self.state = ev.get("value"), "finished"
        elif kind == "error":
            self.error, self.state = str(ev.get("message", "")), "failed"
        elif kind == "cancelled":
            self.state = "cancelled"

    def _ended(self) -> list[dict[str, Any]]:
        extra: list[dict[str, Any]] = []
        self._threads[1].join(timeout=1.0)  # the end of stderr, for the message
        _close_quietly(self._proc.stdin)
        self.returncode = self._proc.returncode
        if self.state == "running":
            how = f"signal {-self.returncode}" if self.returncode < 0 else f"exit {self.returncode}"
            if self._cancel_asked and self.returncode in (0, -signal.SIGTERM, -signal.SIGKILL):
                self.state = "cancelled"
                extra.append({"type": "cancelled"})
            else:
                tail = next((s for s in reversed(self._stderr) if s.strip()), "")
                self.error = f"the {self.name} worker stopped unexpectedly ({how})" + (f": {tail.strip()}" if tail else "")
                self.state = "failed"
                extra.append({"type": "error", "message": self.error})
        extra.append({"type": "exit", "code": self.returncode, "state": self.state})
        return extra

    def wait(self, timeout: float | None = None) -> bool:
        """Wait for the worker to end (True when it did in time); the next :meth:`poll` then
        returns its last events and the end."""
        if self._proc is None:
            return True
        try:
            self._proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return False
        self._pending += self._drain(block=True)  # up to the end of its output
        return True

    def stderr_tail(self) -> list[str]:
        return list(self._stderr)

    def close(self, timeout: float = 10.0) -> None:
        """Cancel a running worker, wait for it (then kill it); its last events wait for :meth:`poll`."""
        if self.running:
            self.cancel()
            if not self.wait(timeout):
                self._proc.kill()
                self._proc.wait(timeout=5)
        if self._proc is not None:
            self._pending += self._drain(block=not self.running and not self._eof)  # for the next poll()
            _close_quietly(self._proc.stdin)
        if self._finalizer is not None:
            self._finalizer.detach()


_EOF = object()


def _pump(stream, sink) -> None:
    """JSON lines into the event queue, or stderr lines into the tail (a function, so that the
    thread does not keep the job alive)."""
    for line in stream:
        if isinstance(sink, collections.deque):
            sink.append(line)
            continue
        try:
            ev = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(ev, dict):
            sink.put(ev)
    if isinstance(sink, queue.Queue):
        sink.put(_EOF)
    stream.close()


def _reap(proc: subprocess.Popen) -> None:
    """A dropped handle: ask the worker to cancel (stdin closes), give it time, then kill it."""
    _close_quietly(proc.stdin)  # a worker still running reads end-of-file as cancel
    if proc.poll() is None:
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)


def _close_quietly(stream) -> None:
    if stream is not None and not stream.closed:
        try:
            stream.close()
        except OSError:  # the worker is gone: a broken pipe on the last flush
            pass
