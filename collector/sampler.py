"""The sampler: one recording session in its own worker process (a :mod:`touche.live` job).

A 90 Hz sampler thread inside the GUI process is at the mercy of the GUI's work and of the
GIL (measured here: p99 12 ms off the tick); in its own process it keeps p99 near 1 ms. So the
Record page runs :func:`record` as a job: the worker owns the device, builds its
:class:`~collector.recorder.Recorder`, shares the latest frames and its status with the GUI
through a :class:`~touche.live.SharedRing` of :data:`RING` rows, and reports takes and errors as
job events. The file is written by a writer process of its own
(:class:`~collector.file_writer.BackgroundWriter`, started before this process asks for
real-time priority), so no HDF5 write or flush happens here; with a recogniser run chosen, that
process also judges each take, and its ``recognition`` events come back through here (a missed
class may be asked again: ``SessionConfig.more_of_weak``). The GUI's commands (redo, pause,
resume, stop; cancel means stop) arrive as job commands and are applied at the next tick. When
the GUI goes away (its end of the pipe closes), the session ends cleanly and the file is
complete.

:class:`collector.record_model.RecordModel` is the model side.
"""

from __future__ import annotations

import gc
import os
import signal
import time
from pathlib import Path
from typing import Any

from collector.file_writer import FRAME_COLUMNS
from collector.session import STATES, Session, SessionConfig, Subject
from touche import ToucheError
from touche.live import JobContext, RingLayout, SharedRing, job_target

# what the GUI reads many times a second: the latest frames, and the sampler's status
RING = RingLayout(
    columns=FRAME_COLUMNS,
    status=("state", "prompted", "next", "takes_done", "takes_total", "flagged", "seconds_left", "dropped",
            "late", "lost", "deviation_ms", "max_deviation_ms", "stream_t", "ready"),
)
SESSION_COMMANDS = ("redo", "pause", "resume", "stop")


class SamplerError(ToucheError):
    pass


def build_device(source: str, options: dict[str, Any], hid_button: str | None = None):
    from collector.devices import open_device

    if source == "hid":
        from collector.devices.hid import HidButton, parse_button_spec

        return HidButton(None, **parse_button_spec(hid_button or ""))
    dev = open_device(source, **options)
    if hid_button:
        from collector.devices.hid import HidButton, parse_button_spec

        dev = HidButton(dev, **parse_button_spec(hid_button))
    return dev


def raise_priority(wanted: str) -> str:
    """Ask the OS to favour this process: ``realtime`` (SCHED_FIFO, falling back to ``high``),
    ``high`` (nice -10) or ``normal``. Returns what was obtained. The sampler sleeps until 2 ms
    before each tick, so a real-time priority costs little CPU."""
    if wanted == "realtime" and hasattr(os, "sched_setscheduler"):
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
            return "realtime"
        except (OSError, PermissionError):
            wanted = "high"
    if wanted == "high":
        try:
            os.nice(-10)
            return "high"
        except (OSError, PermissionError):
            pass
    return "normal"


class _Publisher:
    """The recorder's callbacks: rows and status into the ring, events out, commands in."""

    def __init__(self, ctx: JobContext, ring: SharedRing, session: Session) -> None:
        self.ctx, self.ring, self.session = ctx, ring, session
        self.rec = None
        self.parent_gone = False

    def on_block(self, i0: int, cols: dict) -> None:
        self.ring.write(i0, cols)
        st = self.session.status()
        stats = self.rec.stats
        dev = stats.deviations[-1] * 1e3 if len(stats.deviations) else 0.0
        self.ring.set_status(
            state=STATES.index(st["state"]), prompted=st["prompted"], next=st["next"], takes_done=st["takes_done"],
            takes_total=st["takes_total"], flagged=st["takes_flagged"], seconds_left=st["seconds_left"],
            dropped=stats.dropped, late=stats.late, lost=stats.lost, deviation_ms=dev,
            max_deviation_ms=max(self.ring.get("max_deviation_ms"), abs(dev)), stream_t=float(cols["t"][-1]),
        )
        for cmd in self.ctx.take_commands():
            name = cmd["cmd"]
            if name == "cancel":  # the GUI cancels a job, or has gone: end the session, keep the file
                self.parent_gone |= cmd.get("reason") == "parent gone"
                name = "stop"
            if name in SESSION_COMMANDS:
                self.rec.commands.append(name)

    def on_writer_event(self, ev: dict) -> None:
        """From the file writer (called on the tick thread, between frames): a take judged."""
        if ev["type"] == "recognition":
            added = self.session.on_recognition(ev["index"], ev["recognised"])
            self.ctx.emit("recognition", **{k: v for k, v in ev.items() if k != "type"}, asked_again=added)

    def on_event(self, ev) -> None:
        if ev.kind in ("take", "flags") and ev.take is not None:
            k = ev.take
            self.ctx.emit(ev.kind, index=k.index, start=k.start, stop=k.stop, prompted=k.prompted, label=k.label,
                          flags=k.flags)
        else:
            self.ctx.emit(ev.kind, frame=ev.frame, label=ev.label)


@job_target
def record(ctx: JobContext, *, ring: str, rows: int, source: str, options: dict, subject: dict, config: dict,
           path: str, hid_button: str | None = None, speed: float = 1.0, realtime: bool = True,
           overwrite: bool = False, max_seconds: float | None = None, priority: str = "normal",
           spin_s: float = 0.002, name: str | None = None, video: dict | None = None,
           recognizer: str | None = None, live: dict | None = None) -> dict:
    """Record one session (the spec :meth:`RecordModel.spec` writes) into ``path``.

    ``recognizer``: a gesture recogniser run folder judging each take (in the file writer's
    process); ``live``: the ring ``{"path", "rows"}`` where it publishes its frames.
    """
    from collector.recorder import Recorder, ScaledClock, open_writer, run_recording

    shared = SharedRing(ring, RING, rows)
    session = Session(config=SessionConfig(**{**config, "classes": tuple(config["classes"])}), subject=Subject(**subject))
    pub = _Publisher(ctx, shared, session)
    signal.signal(signal.SIGTERM, lambda *_: ctx.command({"cmd": "stop"}))  # terminate = finish the file
    clock = ScaledClock(float(speed)) if float(speed) != 1.0 else time.monotonic
    try:
        device = build_device(source, options, hid_button)
        device.open()
        try:
            writer = open_writer(device, session, path, name=name, overwrite=overwrite, background=realtime,
                                 recognizer=recognizer, live=live, on_event=pub.on_writer_event)
            obtained = raise_priority(priority)  # after the writer has started: it keeps normal priority
            pub.rec = Recorder(device, session, writer, realtime=realtime, clock=clock, spin_s=spin_s,
                               on_block=pub.on_block, on_event=pub.on_event)
            camera = None
            if video is not None:
                from collector.video import start_video_for

                camera = start_video_for(path, video)
            gc.collect()
            gc.freeze()  # start-up objects leave the collector's generations: shorter GC pauses per tick
            shared.set_status(ready=1)
            ctx.emit("sampling", pid=os.getpid(), priority=obtained)
            out, stats = run_recording(pub.rec, writer, video=camera, max_seconds=max_seconds)
        finally:
            device.close()
        return {"path": str(out), "stats": stats.summary(), "good": session.good_takes}
    finally:
        shared.close()
        if pub.parent_gone:  # nobody will clean up after us
            Path(ring).unlink(missing_ok=True)
