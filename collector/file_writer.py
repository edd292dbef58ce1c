"""The file writer: a recording's HDF5 appends and flushes, in a process of their own.

An HDF5 append and flush take up to a few milliseconds and hold the GIL (h5py), so on the
sampler's tick thread, or in a thread beside it, they make ticks late. Here the recorder's sink
is :class:`BackgroundWriter`: each block of frames goes into a shared-memory ring of
:data:`WRITER_RING` rows (a copy of a few hundred bytes), each segment and flag change goes as a
JSON command, and :func:`write_stream`, a :mod:`touche.live` job started by the sink, reads the
ring in order and writes the crash-safe ``LiveStreamWriter`` file, flushed every
``flush_interval`` seconds (0.8 s: with the 30 ms poll a ``kill -9`` of everything loses
under 1 s). The optional recogniser (:mod:`collector.take_recognition`) runs in the same
process, on the same frames, off the tick path.

Memory is bounded: the ring holds ``seconds`` (60) of frames and the writer publishes how far
it has read (``consumed``); the sink waits rather than overwrite unread rows (the ticks missed
meanwhile are written as DROPPED copies by the recorder), so nothing recorded is lost.

If the sampler dies (``kill -9``), the writer reads what is left in the ring, flushes it and
leaves the file for ``touche recover`` (the take being held has no segment yet): nothing that
reached the ring is lost. If the writer dies, the sink raises :class:`WriterError` at the next
block and the recording ends with the file as last flushed.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from touche import ToucheError
from touche.live import Job, JobContext, RingLayout, SharedRing, job_target, new_ring_path

# the columns of one frame, as the recorder produces them (the GUI's ring uses them too)
FRAME_COLUMNS = (("t", 1), ("head", 7), ("left", 7), ("right", 7), ("tracked", 3), ("button", 1), ("label", 1),
                 ("frame_flags", 1))
WRITER_RING = RingLayout(columns=FRAME_COLUMNS, status=("consumed",))
FLUSH_INTERVAL = 0.8
POLL_S = 0.03  # how often the writer looks at the ring
HEALTH_S = 0.1  # how often the sink looks at the writer's events (from the tick thread: a queue read)


class WriterError(ToucheError):
    pass


def read_rows(ring: SharedRing, i0: int, i1: int) -> dict[str, np.ndarray]:
    """Rows ``i0 .. i1 - 1`` of ``ring`` by column (width-1 columns 1-D); the caller makes sure
    the writer has not wrapped over them."""
    block = ring.data[np.arange(i0, i1) % ring.rows]
    return {name: block[:, sl] if sl.stop - sl.start > 1 else block[:, sl.start] for name, sl in ring.layout.slices.items()}


class BackgroundWriter:
    """The recorder's sink that hands the file to :func:`write_stream` in its own process.

    It takes what ``LiveStreamWriter`` takes (``path``, ``name`` and the stream's metadata) plus
    ``recognizer`` (a run folder: judge each take with the gesture recogniser), ``live``
    (``{"path", "rows"}`` of a :data:`~collector.take_recognition.LIVE_RECOGNITION` ring: where to
    publish the recogniser's frames for a view) and ``on_event`` (called from
    :meth:`append` with the writer's events, e.g. ``recognition``). Starting waits until the
    file exists, so a bad path fails here, with one line.
    """

    def __init__(self, path: str | os.PathLike, name: str, *, fps: float, flush_interval: float = FLUSH_INTERVAL,
                 seconds: float = 60.0, recognizer: str | None = None, live: dict | None = None,
                 on_event: Callable[[dict], None] | None = None, start_timeout: float = 120.0, **meta: Any) -> None:
        self.path = Path(path)
        self.name = name
        self.on_event = on_event
        self.rows = max(64, int(seconds * fps))
        self._ring = SharedRing(new_ring_path("writer"), WRITER_RING, self.rows, create=True)
        self._n = 0
        self._next_health = 0.0
        self.waits = 0  # blocks that had to wait for the writer to catch up
        self.closed = False
        spec = {"ring": str(self._ring.path), "rows": self.rows, "path": str(self.path), "name": name,
                "meta": {"fps": float(fps), **meta}, "flush_interval": float(flush_interval),
                "recognizer": recognizer, "live": live}
        self._job = Job("collector.file_writer:write_stream", spec, name="file writer").start()
        self._wait_ready(start_timeout)

    def _wait_ready(self, timeout: float) -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for ev in self._job.poll():
                if ev["type"] == "ready":
                    return
            if self._job.state == "failed":
                self._ring.unlink()
                raise WriterError(self._job.error)
            time.sleep(0.01)
        self._job.close(timeout=5)
        self._ring.unlink()
        raise WriterError(f"{self.path}: the file writer did not start within {timeout:.0f} s")

    # --- the sink's interface (as LiveStreamWriter) ------------------------------------------
    @property
    def n_frames(self) -> int:
        return self._n

    def append(self, t, head, left, right, tracked, button, label=None, frame_flags=None) -> None:
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        k = t.shape[0]
        zeros = np.zeros(k)
        cols = {"t": t, "head": head, "left": left, "right": right, "tracked": tracked, "button": button,
                "label": zeros if label is None else label, "frame_flags": zeros if frame_flags is None else frame_flags}
        if self._n + k - int(self._ring.get("consumed")) > self.rows:
            self._wait_for_room(k)
        self._ring.write(self._n, cols)
        self._n += k
        now = time.monotonic()
        if now >= self._next_health:
            self._next_health = now + HEALTH_S
            self.poll()

    def _wait_for_room(self, k: int) -> None:
        """The writer is a whole ring behind (a stalled disk): wait, never overwrite unread rows."""
        self.waits += 1
        while self._n + k - int(self._ring.get("consumed")) > self.rows:
            self.poll()
            time.sleep(0.002)

    def add_segment(self, start: int, stop: int, label: int, prompted: int | None = None, flags: int = 0) -> None:
        self._send("segment", start=int(start), stop=int(stop), label=int(label),
                   prompted=int(label if prompted is None else prompted), flags=int(flags))

    def set_segment_flags(self, index: int, flags: int) -> None:
        self._send("segment_flags", index=int(index), flags=int(flags))

    def _send(self, cmd: str, **payload: Any) -> None:
        if not self._job.send(cmd, **payload):
            self.poll()
            raise WriterError(f"{self.path}: the file writer is gone ({self._job.error or 'no reason given'})")

    def flush(self) -> None:
        """Frames are handed over as they come; the writer flushes on its own clock."""
        self.poll()

    def poll(self) -> None:
        """Hand the writer's events to ``on_event``; raise :class:`WriterError` if it failed."""
        for ev in self._job.poll():
            if self.on_event is not None and ev["type"] not in ("started", "ready", "exit"):
                self.on_event(ev)
        if self._job.state == "failed":
            raise WriterError(f"{self.path}: the file writer stopped: {self._job.error}")

    def close(self, timeout: float = 300.0) -> Path:
        """Let the writer write every frame handed over, finish the file, and return its path."""
        if self.closed:
            return self.path
        self.closed = True
        try:
            if self._job.running:
                self._job.send("finish", frames=self._n)
            if not self._job.wait(timeout):
                self._job.close(timeout=5)
            self.poll()
            if self._job.state != "finished":
                raise WriterError(f"{self.path}: the file writer ended without finishing the file "
                                  f"({self._job.error or self._job.state}); run `touche recover {self.path}`")
            return Path(self._job.result["path"])
        finally:
            self._ring.unlink()


class _Writer:
    """``LiveStreamWriter`` flushed on this loop's clock (its own clock never fires)."""

    def __init__(self, path: str, name: str, flush_interval: float, **kw: Any) -> None:
        from touche.data import LiveStreamWriter

        self.live = LiveStreamWriter(path, name, flush_interval=float("inf"), **kw)
        self.flush_interval = flush_interval
        self._last_flush = time.monotonic()

    def flush_if_due(self) -> None:
        if time.monotonic() - self._last_flush >= self.flush_interval:
            self.flush()

    def flush(self) -> None:
        self.live.flush()
        self._last_flush = time.monotonic()


def normal_priority() -> None:
    """The writer is started by a sampler that may run at real-time priority: it must not."""
    if hasattr(os, "sched_getscheduler") and os.sched_getscheduler(0) != os.SCHED_OTHER:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    nice = os.nice(0)
    if nice < 0:
        os.nice(-nice)


@job_target
def write_stream(ctx: JobContext, *, ring: str, rows: int, path: str, name: str, meta: dict,
                 flush_interval: float = FLUSH_INTERVAL, recognizer: str | None = None,
                 live: dict | None = None) -> dict:
    """The writer process (see the module doc): ring rows and segment commands into ``path``."""
    normal_priority()
    frames = SharedRing(ring, WRITER_RING, rows)
    Path(ring).unlink(missing_ok=True)  # mapped now: nothing is left in /dev/shm whatever happens
    writer = _Writer(path, name, flush_interval, **meta)
    judge = None
    if recognizer:
        from collector.take_recognition import TakeRecognition

        judge = TakeRecognition.load(recognizer, fps=float(meta["fps"]), live=live)
    ctx.emit("ready")
    loop = _WriterLoop(ctx, frames, writer, judge)
    try:
        if not loop.run():
            # the sampler is gone: every frame it published is on disk now; the file stays
            # "in progress" (the held take has no segment yet) for `touche recover`
            writer.flush()
            return {"path": path, "frames": loop.done, "complete": False}
        out = writer.live.close()
        if judge is not None:
            for ev in judge.finish(loop.done):
                ctx.emit("recognition", **ev)
            judge.write(out, name)
        return {"path": str(out), "frames": loop.done, "complete": True}
    finally:
        frames.close()
        if judge is not None:
            judge.close()


class _WriterLoop:
    """Reads the ring in order into the writer (and the recogniser) until told to finish."""

    def __init__(self, ctx: JobContext, frames: SharedRing, writer: _Writer, judge) -> None:
        self.ctx, self.frames, self.writer, self.judge = ctx, frames, writer, judge
        self.done = 0
        self.finish_at: int | None = None
        self.orphaned = False

    def run(self) -> bool:
        """True when the sampler asked to finish (all frames written), False when it is gone."""
        while True:
            self._commands()
            self._read()
            if self.finish_at is not None and self.done >= self.finish_at:
                return True
            if self.orphaned:
                self._read()  # whatever the sampler published before it went
                return False
            self.writer.flush_if_due()
            time.sleep(POLL_S)

    def _commands(self) -> None:
        live = self.writer.live
        for cmd in self.ctx.take_commands():
            kind = cmd["cmd"]
            if kind == "segment":
                live.add_segment(cmd["start"], cmd["stop"], cmd["label"], cmd["prompted"], cmd["flags"])
                if self.judge is not None:
                    self.judge.add_take(live.n_segments - 1, cmd["start"], cmd["stop"], cmd["prompted"], cmd["label"])
            elif kind == "segment_flags":
                live.set_segment_flags(cmd["index"], cmd["flags"])
            elif kind == "finish":
                self.finish_at = int(cmd["frames"])
            elif kind == "cancel":
                self.orphaned = True

    def _read(self) -> None:
        count = self.frames.count
        while self.done < count:
            i1 = min(count, self.done + 900)  # 10 s at a time: the flush stays on time after a backlog
            cols = read_rows(self.frames, self.done, i1)
            self.writer.live.append(**cols)
            self.writer.flush_if_due()
            if self.judge is not None:
                for ev in self.judge.feed(self.done, cols):
                    self.ctx.emit("recognition", **ev)
            self.done = i1
            self.frames.set_status(consumed=self.done)
