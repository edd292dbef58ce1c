"""The recorder: a fixed-rate sampler that drives the session and writes the stream.

Each tick it reads the device, steps the :class:`~collector.session.Session`, and appends the
frame to a sink: the crash-safe writer (for recordings, made by :func:`open_writer`: in real
time a :class:`collector.file_writer.BackgroundWriter`, which hands the frames to a writer
process so that no file write or flush happens on the tick thread; otherwise a
``touche.data.LiveStreamWriter``) or :class:`MemorySink` (generation in memory). In real time the ticks are
scheduled on a monotonic clock at ``t0 + i / fps`` and reached with a sleep-then-spin wait;
a tick woken more than half a period late is flagged LATE, ticks missed entirely are written
as copies of the previous frame flagged DROPPED, and a device that disconnects flags its
frames DEVICE_LOST (the session flags the take) while the recorder keeps trying to reopen it.
At ``realtime=False`` the ticks follow each other without waiting (stream time ``i / fps``),
in blocks, as fast as the device can produce them.

The recorder runs wherever it is put: headless in the CLI's process, or in the sampler
process (:mod:`collector.sampler`) beside the GUI.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from collector.devices.base import DeviceLost, DeviceUnavailable, Sample
from collector.session import Event, Session
from touche.data import GestureStream, LiveStreamWriter, make_segments
from touche.data.names import check_name
from touche.data.schema import FrameFlag

IDENTITY = np.array([0, 0, 0, 0, 0, 0, 1.0])


class MemorySink:
    """Collects frames and segments in memory and turns them into a ``GestureStream``."""

    def __init__(self) -> None:
        self._blocks: dict[str, list[np.ndarray]] = {k: [] for k in
                                                     ("t", "head", "left", "right", "tracked", "button", "frame_flags")}
        self.segments: list[list[int]] = []
        self.n_frames = 0

    def append(self, t, head, left, right, tracked, button, label=None, frame_flags=None) -> None:
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        k = len(t)
        for key, arr in (("t", t), ("head", head), ("left", left), ("right", right), ("tracked", tracked),
                         ("button", button), ("frame_flags", frame_flags if frame_flags is not None else np.zeros(k))):
            self._blocks[key].append(np.array(arr).reshape((k, *np.shape(arr)[1:]) if np.ndim(arr) > 1 else (k,)))
        self.n_frames += k

    def add_segment(self, start, stop, label, prompted=None, flags=0) -> None:
        self.segments.append([int(start), int(stop), int(label), int(label if prompted is None else prompted), int(flags)])

    def set_segment_flags(self, index: int, flags: int) -> None:
        self.segments[index][4] = int(flags)

    def flush(self) -> None:
        pass

    def to_stream(self, name: str, **meta) -> GestureStream:
        cols = {k: np.concatenate(v) if v else np.zeros(0) for k, v in self._blocks.items()}
        n = self.n_frames
        for key in ("head", "left", "right"):
            cols[key] = cols[key].reshape(n, 7)
        return GestureStream.from_segments(
            name, cols["t"], cols["head"], cols["left"], cols["right"], make_segments(self.segments),
            tracked=cols["tracked"].reshape(n, 3), button=cols["button"].astype(bool),
            frame_flags=cols["frame_flags"].astype(np.uint8), **meta,
        )


@dataclass
class RecorderStats:
    frames: int = 0
    dropped: int = 0
    late: int = 0
    lost: int = 0
    reconnects: int = 0
    _dev: np.ndarray = field(default_factory=lambda: np.zeros(4096))
    _n_dev: int = 0

    def add_deviation(self, d: float) -> None:
        if self._n_dev == len(self._dev):
            self._dev = np.concatenate([self._dev, np.zeros(len(self._dev))])
        self._dev[self._n_dev] = d
        self._n_dev += 1

    @property
    def deviations(self) -> np.ndarray:
        """Wake-up time minus scheduled tick time (s) of every sampled tick (real time only)."""
        return self._dev[: self._n_dev]

    def summary(self) -> dict:
        d = np.abs(self.deviations) * 1e3
        pct = (lambda q: float(np.percentile(d, q))) if len(d) else (lambda q: float("nan"))
        return {
            "frames": self.frames, "dropped": self.dropped, "late": self.late, "lost": self.lost,
            "p50_ms": pct(50), "p99_ms": pct(99), "max_ms": float(d.max()) if len(d) else float("nan"),
        }


class ScaledClock:
    """A monotonic clock running ``rate`` times faster than real time (replay or simulate faster)."""

    def __init__(self, rate: float) -> None:
        if rate <= 0:
            raise ValueError(f"clock rate must be positive, not {rate}")
        self.rate = float(rate)

    def __call__(self) -> float:
        return time.monotonic() * self.rate


def wait_until(target: float, clock: Callable[[], float] = time.monotonic, spin_s: float = 0.002) -> float:
    """Sleep until ``spin_s`` (real seconds) before ``target``, then spin on ``clock``; returns
    the wake time. ``clock`` may run faster than real time (its ``rate`` attribute)."""
    rate = getattr(clock, "rate", 1.0)
    now = clock()
    if (target - now) / rate > spin_s:
        time.sleep((target - now) / rate - spin_s)
    now = clock()
    while now < target:
        now = clock()
    return now


class Recorder:
    """Drive ``session`` from ``device`` at ``fps`` into ``sink`` (see the module doc)."""

    def __init__(
        self,
        device,
        session: Session,
        sink,
        *,
        realtime: bool = True,
        clock: Callable[[], float] = time.monotonic,
        spin_s: float = 0.002,
        block: int = 9,
        reconnect_s: float = 1.0,
        on_block: Callable[[int, dict], None] | None = None,
        on_event: Callable[[Event], None] | None = None,
    ) -> None:
        self.device = device
        self.session = session
        self.sink = sink
        self.fps = float(session.config.fps)
        self.realtime = realtime
        self.clock = clock
        self.spin_s = spin_s
        self.block = max(1, int(block))
        self.reconnect_s = reconnect_s
        self.on_block = on_block
        self.on_event = on_event
        self.stats = RecorderStats()
        self._last = np.tile(IDENTITY, (3, 1))
        self._last_button = False
        self._last_tracked = np.ones(3, dtype=bool)
        self._connected = True
        self._reopened = False
        self._next_reconnect = 0.0
        if session.truth is None and hasattr(device, "annotate"):
            session.truth = device.annotate
        if session.script is None and session.state == "ready" and getattr(device, "prompt_script", None):
            script = device.prompt_script()
            if script:
                session.follow(script)  # a replay: the prompts follow the replayed takes
        self.t_origin: float | None = None  # clock time of frame 0
        self.commands: list[str] = []  # "redo", "pause", "resume", "stop": applied at the next tick

    # --- running -------------------------------------------------------------------------------
    def run(self, stop: Callable[[], bool] | None = None, max_seconds: float | None = None) -> RecorderStats:
        """Record until the session is done (or ``stop()`` is true, or ``max_seconds`` of stream)."""
        stop = stop or (lambda: False)
        limit = None if max_seconds is None else int(round(max_seconds * self.fps))
        self._events(self.session.start(0.0))
        i = 0
        t_origin = self.t_origin = self.clock()
        try:
            while (not self.session.done and not stop() and (limit is None or i < limit)
                   and not getattr(self.device, "finished", False)):
                self._apply_commands(i)
                if self.realtime:
                    i = self._tick_realtime(i, t_origin)
                else:
                    k = self.block if limit is None else min(self.block, limit - i)
                    self._block_fast(i, k)
                    i += k
        finally:
            self._events(self.session.stop(i))
            self.sink.flush()
        return self.stats

    def _apply_commands(self, i: int) -> None:
        while self.commands:
            cmd = self.commands.pop(0)
            if cmd == "redo":
                self._events(self.session.redo())
            elif cmd == "pause":
                self.session.pause()
            elif cmd == "resume":
                self.session.resume()
            elif cmd == "stop":
                self._events(self.session.stop(i))

    def _tick_realtime(self, i: int, t_origin: float) -> int:
        target = t_origin + i / self.fps
        now = wait_until(target, self.clock, self.spin_s)
        deviation = now - target
        self.stats.add_deviation(deviation)  # how late it woke for the tick it aimed at
        missed = int(deviation * self.fps)
        if missed >= 1:  # whole ticks slept through: keep the rate, repeat the previous frame
            ts = (i + np.arange(missed)) / self.fps
            poses = np.repeat(self._last[None], missed, axis=0)
            flags = np.full(missed, int(FrameFlag.DROPPED), dtype=np.uint8)
            tracked = np.repeat(self._last_tracked[None], missed, axis=0)
            button = np.full(missed, self._last_button)
            self._process(i, ts, poses, tracked, button, np.full(missed, self._connected), flags)
            self.stats.dropped += missed
            i += missed
            deviation = now - (t_origin + i / self.fps)
        t = max(now - t_origin, i / self.fps)
        flag = int(FrameFlag.LATE) if deviation > 0.5 / self.fps else 0
        self.stats.late += bool(flag)
        poses, tracked, button, ok, f = self._read_one(t)
        self._process(i, np.array([t]), poses[None], tracked[None], np.array([button]), np.array([ok]),
                      np.array([flag | f], dtype=np.uint8))
        return i + 1

    def _block_fast(self, i0: int, k: int) -> None:
        ts = (i0 + np.arange(k)) / self.fps
        flags = np.zeros(k, dtype=np.uint8)
        read_many = getattr(self.device, "read_many", None)
        if read_many is not None and self._connected:
            try:
                poses, tracked, button = read_many(ts)
                self._process(i0, ts, np.asarray(poses, np.float64), np.asarray(tracked, bool),
                              np.asarray(button, bool), np.ones(k, bool), flags)
                return
            except DeviceLost:
                pass
        rows = [self._read_one(float(t)) for t in ts]
        poses = np.stack([r[0] for r in rows])
        tracked = np.stack([r[1] for r in rows])
        button = np.array([r[2] for r in rows])
        ok = np.array([r[3] for r in rows])
        flags = np.array([r[4] for r in rows], dtype=np.uint8)
        self._process(i0, ts, poses, tracked, button, ok, flags)

    def _read_one(self, t: float) -> tuple[np.ndarray, np.ndarray, bool, bool, int]:
        """(poses, tracked, button, connected, frame flags) for one tick at stream time ``t``."""
        if not self._connected:
            if t < self._next_reconnect:
                return self._last.copy(), np.zeros(3, bool), False, False, int(FrameFlag.DEVICE_LOST)
            try:
                self.device.open()
                self._connected = True
                self._reopened = True
            except (DeviceUnavailable, DeviceLost, OSError):
                self._next_reconnect = t + self.reconnect_s
                return self._last.copy(), np.zeros(3, bool), False, False, int(FrameFlag.DEVICE_LOST)
        try:
            sample: Sample | None = self.device.read(t)
        except (DeviceLost, OSError):
            self._connected = False
            self._next_reconnect = t + self.reconnect_s
            try:
                self.device.close()
            except (DeviceLost, OSError):
                pass
            return self._last.copy(), np.zeros(3, bool), False, False, int(FrameFlag.DEVICE_LOST)
        if self._reopened:
            self._reopened = False
            self.stats.reconnects += 1
        if sample is None:
            self.stats.dropped += 1
            return self._last.copy(), self._last_tracked.copy(), self._last_button, True, int(FrameFlag.DROPPED)
        return sample.poses, sample.tracked, sample.button, True, 0

    # --- one block of frames -------------------------------------------------------------------
    def _process(self, i0, ts, poses, tracked, button, ok, flags) -> None:
        k = len(ts)
        poses = np.array(poses, dtype=np.float64)
        # an untracked device repeats its last tracked pose (schema v1)
        last = self._last
        for r in range(k):
            bad = ~tracked[r]
            if bad.any():
                poses[r, bad] = last[bad]
            last = poses[r]
        self._last = last.copy()
        self._last_button = bool(button[-1])
        self._last_tracked = np.array(tracked[-1], dtype=bool)
        label = np.zeros(k, dtype=np.int8)
        session = self.session
        for r in range(k):
            self._events(session.step(i0 + r, float(ts[r]), bool(button[r]), bool(ok[r]), bool(tracked[r].all())))
            if session.state == "take":
                label[r] = session.prompted
        self.stats.frames += k
        self.stats.lost += int(np.count_nonzero(~ok))
        cols = {"t": ts, "head": poses[:, 0], "left": poses[:, 1], "right": poses[:, 2], "tracked": tracked,
                "button": button, "label": label, "frame_flags": flags}
        self.sink.append(**cols)
        if self.on_block is not None:
            self.on_block(i0, cols)

    def _events(self, events: list[Event]) -> None:
        for ev in events:
            if ev.kind == "take" and ev.take is not None:
                k = ev.take
                self.sink.add_segment(k.start, k.stop, k.label, k.prompted, k.flags)
            elif ev.kind == "flags" and ev.take is not None:
                self.sink.set_segment_flags(ev.take.index, ev.take.flags)
            elif ev.kind == "prompt" and hasattr(self.device, "prompt"):
                self.device.prompt(ev.label, self.session.t)
            if self.on_event is not None:
                self.on_event(ev)


def open_writer(device, session: Session, path: str | Path, *, name: str | None = None, source: str = "",
                overwrite: bool = False, attrs: dict | None = None, flush_interval: float = 0.9,
                background: bool = False, **background_kw):
    """The crash-safe writer of one session's stream, with the subject's and session's metadata.

    ``background=True`` (real time): a :class:`collector.file_writer.BackgroundWriter`, which
    writes and flushes the file in a process of its own, off the tick thread (it takes
    ``recognizer``, ``live`` and ``on_event`` too); otherwise a ``LiveStreamWriter`` here.
    """
    subj = session.subject
    meta = {"notes": subj.notes, "blade_m": session.config.blade_m, "session_seed": session.config.seed,
            "reps": session.config.reps}
    if subj.arm_length_m:
        meta["arm_length_m"] = float(subj.arm_length_m)
    meta.update(attrs or {})
    name = name or f"{subj.name}_{time.strftime('%Y%m%d_%H%M%S')}"
    kw = {"fps": session.config.fps, "subject": subj.name, "source": source or getattr(device, "name", ""),
          "height_m": subj.height_m, "handedness": subj.handedness, "attrs": meta, "overwrite": overwrite}
    if background:
        from collector.file_writer import FLUSH_INTERVAL, BackgroundWriter

        return BackgroundWriter(path, name, flush_interval=min(flush_interval, FLUSH_INTERVAL), **kw, **background_kw)
    return LiveStreamWriter(path, name, flush_interval=flush_interval, **kw)


def run_recording(rec: Recorder, writer: LiveStreamWriter, *, video=None, stop: Callable[[], bool] | None = None,
                  max_seconds: float | None = None) -> tuple[Path, RecorderStats]:
    """Run ``rec`` to the end, then close the file (and attach the reference video, if any)."""
    try:
        if video is not None:
            video.start(rec.clock)
        stats = rec.run(stop=stop, max_seconds=max_seconds)
    finally:
        video_t = video.stop() if video is not None else None
        out = writer.close()
        if video is not None and rec.t_origin is not None:
            from collector.video import attach_video

            attach_video(out, writer.name, video.path, video_t - rec.t_origin)
    return out, stats


def record_to_file(
    device,
    session: Session,
    path: str | Path,
    *,
    name: str | None = None,
    source: str = "",
    realtime: bool = True,
    overwrite: bool = False,
    attrs: dict | None = None,
    stop: Callable[[], bool] | None = None,
    max_seconds: float | None = None,
    flush_interval: float = 0.9,
    video=None,
    writer_kw: dict | None = None,
    **recorder_kw,
) -> tuple[Path, RecorderStats]:
    """Record one session into a new gestures file through the crash-safe writer.

    In real time the file is written off the tick thread (``open_writer(background=True)``;
    ``writer_kw`` goes to it: ``recognizer``, ``on_event``). ``video`` (optional,
    :class:`collector.video.VideoRecorder`) records the room camera beside the file; its frame
    times are stored as the stream's ``video_t`` dataset.
    """
    name = check_name(name or f"{session.subject.name}_{time.strftime('%Y%m%d_%H%M%S')}", "stream name")  # before the device opens
    device.open()
    try:
        writer = open_writer(device, session, path, name=name, source=source, overwrite=overwrite, attrs=attrs,
                             flush_interval=flush_interval, background=realtime, **(writer_kw or {}))
        rec = Recorder(device, session, writer, realtime=realtime, **recorder_kw)
        return run_recording(rec, writer, video=video, stop=stop, max_seconds=max_seconds)
    finally:
        device.close()
