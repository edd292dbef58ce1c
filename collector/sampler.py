"""The sampler in its own process, and the Qt-free model the Record page views.

A 90 Hz sampler thread inside the GUI process is at the mercy of the GUI's work and of the
GIL (measured here: p99 12 ms off the tick); in its own process it keeps p99 near 1 ms. So the
Record page starts ``python -m collector.sampler SPEC.json RING`` (a plain subprocess: no
pickle, and no re-import of the application's ``__main__``). That process owns the device and
the crash-safe writer and runs :class:`~collector.recorder.Recorder`; it shares the latest
frames and its status with the GUI through a memory-mapped ring (:class:`SharedRing`, a file in
``/dev/shm`` where there is one), and reports takes and errors as JSON lines on stdout. The
GUI's commands (redo, pause, resume, stop) go the other way through a small command ring in
the same mapping.

:class:`RecordModel` is what a view holds: it starts and stops the sampler, polls the ring
(``poll()`` from a GUI timer), keeps the counters, and tells subscribers what changed. It
imports no Qt.
"""

from __future__ import annotations

import dataclasses
import gc
import json
import os
import queue
import signal
import subprocess
import sys
import tempfile
import threading
import time
import weakref
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from collector.session import STATES, SessionConfig, Subject
from touche import ToucheError

# ring columns
COLS = {"t": slice(0, 1), "head": slice(1, 8), "left": slice(8, 15), "right": slice(15, 22),
        "tracked": slice(22, 25), "button": slice(25, 26), "label": slice(26, 27), "flags": slice(27, 28)}
N_COLS = 28
# status slots (float64)
STATUS = ("frames", "state", "prompted", "next", "takes_done", "takes_total", "flagged", "seconds_left",
          "dropped", "late", "lost", "finished", "deviation_ms", "max_deviation_ms", "stream_t", "ready")
N_STATUS = 32
N_CMD = 16
COMMANDS = {"redo": 1, "pause": 2, "resume": 3, "stop": 4}
_HEADER = 8  # int64: magic, rows, cmd_count, ...


class SamplerError(ToucheError):
    pass


class SharedRing:
    """A memory-mapped block: status slots, a command ring and a ring of the last ``rows`` frames.

    One writer (the sampler) and one reader (the GUI). The writer fills a row, then bumps the
    frame count; the reader copies the rows below the count it read first.
    """

    MAGIC = 0x70C8E

    def __init__(self, path: str | os.PathLike, rows: int = 2700, create: bool = False) -> None:
        self.path = Path(path)
        self.rows = int(rows)
        size = _HEADER * 8 + N_STATUS * 8 + (N_CMD + 1) * 8 + self.rows * N_COLS * 8
        if create:
            with open(self.path, "wb") as f:
                f.truncate(size)
        self._mm = np.memmap(self.path, dtype=np.uint8, mode="r+", shape=(size,))
        o = 0
        self.header = self._mm[o : o + _HEADER * 8].view(np.int64)
        o += _HEADER * 8
        self.status = self._mm[o : o + N_STATUS * 8].view(np.float64)
        o += N_STATUS * 8
        self.cmd = self._mm[o : o + (N_CMD + 1) * 8].view(np.int64)
        o += (N_CMD + 1) * 8
        self.data = self._mm[o:].view(np.float64).reshape(self.rows, N_COLS)
        if create:
            self.header[0], self.header[1] = self.MAGIC, self.rows
        elif self.header[0] != self.MAGIC or self.header[1] != self.rows:
            raise SamplerError(f"{self.path}: not a sampler ring of {self.rows} rows")

    # --- writer side ---------------------------------------------------------------------------
    def write_block(self, i0: int, cols: dict) -> None:
        k = len(cols["t"])
        idx = (i0 + np.arange(k)) % self.rows
        d = self.data
        d[idx, 0] = cols["t"]
        d[idx, 1:8] = cols["head"]
        d[idx, 8:15] = cols["left"]
        d[idx, 15:22] = cols["right"]
        d[idx, 22:25] = cols["tracked"]
        d[idx, 25] = cols["button"]
        d[idx, 26] = cols["label"]
        d[idx, 27] = cols["frame_flags"]
        self.status[0] = i0 + k  # publish after the rows

    def set_status(self, **values: float) -> None:
        for k, v in values.items():
            self.status[STATUS.index(k)] = v

    def take_commands(self, seen: int) -> tuple[int, list[str]]:
        count = int(self.cmd[0])
        names = {v: k for k, v in COMMANDS.items()}
        out = [names.get(int(self.cmd[1 + (j % N_CMD)]), "") for j in range(max(seen, count - N_CMD), count)]
        return count, [c for c in out if c]

    # --- reader side ---------------------------------------------------------------------------
    def send(self, command: str) -> None:
        count = int(self.cmd[0])
        self.cmd[1 + (count % N_CMD)] = COMMANDS[command]
        self.cmd[0] = count + 1

    def get_status(self) -> dict[str, float]:
        s = self.status.copy()
        return {k: float(s[i]) for i, k in enumerate(STATUS)}

    def latest(self, n: int) -> dict[str, np.ndarray]:
        """The last ``n`` frames (fewer at the start), oldest first, by column."""
        count = int(self.status[0])
        n = int(min(n, count, self.rows))
        idx = (count - n + np.arange(n)) % self.rows
        block = self.data[idx].copy()
        return {k: block[:, s] if s.stop - s.start > 1 else block[:, s.start] for k, s in COLS.items()}

    def close(self) -> None:
        mm = getattr(self, "_mm", None)
        if mm is not None:
            mm._mmap.close()
            self._mm = None


def _ring_dir() -> Path:
    shm = Path("/dev/shm")
    return shm if shm.is_dir() and os.access(shm, os.W_OK) else Path(tempfile.gettempdir())


# --- the sampler process -----------------------------------------------------------------------
def _emit(obj: dict) -> None:
    sys.stdout.write(json.dumps(obj) + "\n")
    sys.stdout.flush()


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


def sampler_main(spec: dict[str, Any], ring_path: str) -> int:
    """Run one recording as described by ``spec`` (see :meth:`RecordModel.spec`)."""
    from collector.recorder import ScaledClock, record_to_file
    from collector.session import Session

    ring = SharedRing(ring_path, rows=int(spec["rows"]))
    priority = raise_priority(spec.get("priority", "normal"))
    config = SessionConfig(**{**spec["config"], "classes": tuple(spec["config"]["classes"])})
    subject = Subject(**spec["subject"])
    session = Session(config=config, subject=subject)
    commands: list[str] = []
    seen = {"cmd": 0}
    factor = float(spec.get("speed", 1.0))
    clock = ScaledClock(factor) if factor != 1.0 else time.monotonic
    recorder_ref: dict[str, Any] = {}
    parent = os.getppid()
    signal.signal(signal.SIGTERM, lambda *_: commands.append("stop"))  # terminate = finish the file

    def on_block(i0: int, cols: dict) -> None:
        ring.write_block(i0, cols)
        st = session.status()
        stats = recorder_ref["rec"].stats if "rec" in recorder_ref else None
        dev = stats.deviations[-1] * 1e3 if stats is not None and len(stats.deviations) else 0.0
        ring.set_status(
            state=STATES.index(st["state"]), prompted=st["prompted"], next=st["next"], takes_done=st["takes_done"],
            takes_total=st["takes_total"], flagged=st["takes_flagged"], seconds_left=st["seconds_left"],
            dropped=stats.dropped if stats else 0, late=stats.late if stats else 0, lost=stats.lost if stats else 0,
            deviation_ms=dev, max_deviation_ms=max(float(ring.status[STATUS.index("max_deviation_ms")]), abs(dev)),
            stream_t=float(cols["t"][-1]),
        )
        seen["cmd"], new = ring.take_commands(seen["cmd"])
        commands.extend(new)
        if i0 % 90 < len(cols["t"]) and os.getppid() != parent:  # the GUI died: end the session cleanly
            commands.append("stop")

    def on_event(ev) -> None:
        if ev.kind in ("take", "flags") and ev.take is not None:
            k = ev.take
            _emit({"event": ev.kind, "index": k.index, "start": k.start, "stop": k.stop, "prompted": k.prompted,
                   "label": k.label, "flags": k.flags})
        else:
            _emit({"event": ev.kind, "frame": ev.frame, "label": ev.label})

    def on_recorder(rec) -> None:
        rec.commands = commands
        recorder_ref["rec"] = rec

    try:
        device = build_device(spec["source"], spec.get("options", {}), spec.get("hid_button"))
        video = None
        if spec.get("video") is not None:
            from collector.video import start_video_for

            video = start_video_for(spec["path"], spec["video"])
        gc.collect()
        gc.freeze()  # start-up objects leave the collector's generations: shorter GC pauses per tick
        ring.set_status(ready=1)
        _emit({"event": "started", "pid": os.getpid(), "priority": priority})
        path, stats = record_to_file(
            device, session, spec["path"], name=spec.get("name"), realtime=bool(spec.get("realtime", True)),
            overwrite=bool(spec.get("overwrite", False)), clock=clock, on_block=on_block, on_event=on_event,
            video=video, spin_s=float(spec.get("spin_s", 0.002)), on_recorder=on_recorder,
            max_seconds=spec.get("max_seconds"),
        )
        summary = stats.summary()
        _emit({"event": "finished", "path": str(path), "stats": summary, "good": session.good_takes})
        ring.set_status(finished=1)
        return 0
    except ToucheError as e:
        _emit({"event": "error", "message": str(e)})
        ring.set_status(finished=2)
        return 2
    finally:
        ring.close()
        if os.getppid() != parent:  # nobody will clean up after us
            for p in (Path(ring_path), Path(ring_path).with_suffix(".json"), Path(ring_path).with_suffix(".err")):
                p.unlink(missing_ok=True)


# --- the model the Record page views -----------------------------------------------------------
@dataclasses.dataclass
class RecordStatus:
    state: str = "idle"  # idle, starting, + the session's states, finished, error
    prompted: int = 0
    next: int = 0
    takes_done: int = 0
    takes_total: int = 0
    flagged: int = 0
    seconds_left: float = 0.0
    frames: int = 0
    dropped: int = 0
    late: int = 0
    lost: int = 0
    fps: float = 0.0
    deviation_ms: float = 0.0
    max_deviation_ms: float = 0.0
    error: str = ""
    path: str = ""


class RecordModel:
    """Qt-free model of a recording: device choice, subject, protocol, the sampler and its counters.

    Views call :meth:`subscribe` with a callback ``f(model, changed: set[str])``; ``changed``
    names what moved: ``"status"``, ``"frames"``, ``"take"``, ``"prompt"``, ``"state"``.
    """

    def __init__(self, *, source: str = "simulated", options: dict | None = None, subject: Subject | None = None,
                 config: SessionConfig | None = None, out_path: str | os.PathLike | None = None,
                 speed: float = 1.0, rows: int = 2700, hid_button: str | None = None,
                 max_seconds: float | None = None, priority: str = "realtime") -> None:
        self.source = source
        self.options = dict(options or {})
        self.subject = subject or Subject()
        self.config = config or SessionConfig()
        self.out_path = Path(out_path) if out_path else None
        self.speed = float(speed)
        self.rows = rows
        self.hid_button = hid_button
        self.max_seconds = max_seconds  # stop after this much stream time (benchmarks)
        self.priority = priority  # of the sampler process: normal, high (nice -10), realtime (SCHED_FIFO)
        self.obtained_priority = ""
        self.overwrite = False
        self.status = RecordStatus()
        self.final_stats: dict | None = None  # the sampler's summary when it finished
        self.takes: list[dict] = []
        self._subscribers: list[Callable[[RecordModel, set[str]], None]] = []
        self._proc: subprocess.Popen | None = None
        self._ring: SharedRing | None = None
        self._events: queue.Queue = queue.Queue()
        self._reader: threading.Thread | None = None
        self._stderr_path: Path | None = None
        self._last_count = 0
        self._alive = False  # the sampler process ran at the last poll

    # --- observers -----------------------------------------------------------------------------
    def subscribe(self, callback: Callable[[RecordModel, set[str]], None]) -> None:
        self._subscribers.append(callback)

    def _notify(self, changed: set[str]) -> None:
        if changed:
            for cb in list(self._subscribers):
                cb(self, changed)

    # --- choices -------------------------------------------------------------------------------
    @staticmethod
    def backends():
        from collector.devices import available_backends

        return available_backends()

    @staticmethod
    def usb_report() -> str:
        from collector.devices import usb

        backend = usb.get_backend()
        if backend is None:
            return f"cannot list USB devices: {usb.unavailable_reason()}"
        return usb.explain(usb.list_vr_devices(backend))

    def set_source(self, source: str, **options: Any) -> None:
        self.source, self.options = source, options
        self._notify({"source"})

    def set_subject(self, subject: Subject) -> None:
        self.subject = subject
        self._notify({"subject"})

    def set_config(self, config: SessionConfig) -> None:
        self.config = config
        self._notify({"config"})

    @property
    def running(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def spec(self) -> dict[str, Any]:
        opts = dict(self.options)
        if self.source == "simulated":
            opts.setdefault("height_m", self.subject.height_m)
            opts.setdefault("handedness", self.subject.handedness)
            opts.setdefault("seed", self.config.seed)
            opts.setdefault("blade_m", self.config.blade_m)
            if self.subject.arm_length_m:
                opts.setdefault("arm_length_m", self.subject.arm_length_m)
        return {
            "source": self.source, "options": opts, "hid_button": self.hid_button,
            "subject": dataclasses.asdict(self.subject), "config": dataclasses.asdict(self.config),
            "path": str(self.out_path), "speed": self.speed, "realtime": True, "rows": self.rows,
            "overwrite": self.overwrite, "max_seconds": self.max_seconds, "priority": self.priority,
        }

    # --- running -------------------------------------------------------------------------------
    def start(self) -> None:
        if self.running:
            raise SamplerError("a recording is already running")
        if self.out_path is None:
            raise SamplerError("choose the file to record into first")
        if self.out_path.exists() and not self.overwrite:
            raise SamplerError(f"{self.out_path}: already exists: choose another file")
        self.close_ring()
        ring_path = _ring_dir() / f"touche-ring-{os.getpid()}-{id(self):x}"
        self._ring = SharedRing(ring_path, self.rows, create=True)
        spec_path = ring_path.with_suffix(".json")
        spec_path.write_text(json.dumps(self.spec()))
        self._stderr_path = ring_path.with_suffix(".err")
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parents[1])
        env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        with open(self._stderr_path, "wb") as err:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "collector.sampler", str(spec_path), str(ring_path)],
                stdout=subprocess.PIPE, stderr=err, text=True, env=env,
            )
        self._finalizer = weakref.finalize(self, _cleanup, self._proc, ring_path)
        self.takes = []
        self._last_count = 0
        self.status = RecordStatus(state="starting", takes_total=len(self.config.classes) * self.config.reps,
                                   path=str(self.out_path))
        self._reader = threading.Thread(target=_read_events, args=(self._proc.stdout, self._events), daemon=True)
        self._reader.start()
        self._alive = True
        self._notify({"state", "status"})

    def command(self, name: str) -> None:
        if self._ring is not None and self.running:
            self._ring.send(name)

    def redo(self) -> None:
        self.command("redo")

    def pause(self) -> None:
        self.command("pause")

    def resume(self) -> None:
        self.command("resume")

    def stop(self, wait: float = 10.0) -> None:
        """Ask the sampler to finish the session (a held take is kept, INCOMPLETE) and wait for it."""
        if self.running:
            self.command("stop")
            try:
                self._proc.wait(timeout=wait)
            except subprocess.TimeoutExpired:
                self._proc.terminate()
                self._proc.wait(timeout=5)
        self.poll()

    def wait(self, timeout: float) -> bool:
        """Wait for the sampler to end by itself (session done); True when it did."""
        if self._proc is None:
            return True
        try:
            self._proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return False
        self.poll()
        return True

    def latest(self, n: int = 1) -> dict[str, np.ndarray] | None:
        return self._ring.latest(n) if self._ring is not None else None

    def poll(self) -> set[str]:
        """Read the ring and the sampler's events; notify subscribers; returns what changed."""
        changed: set[str] = set()
        st = self.status
        while True:
            try:
                ev = self._events.get_nowait()
            except queue.Empty:
                break
            kind = ev.get("event")
            if kind == "take":
                self.takes.append(ev)
                changed.add("take")
            elif kind == "flags":
                for k in self.takes:
                    if k["index"] == ev["index"]:
                        k["flags"] = ev["flags"]
                changed.add("take")
            elif kind == "error":
                st.state, st.error = "error", ev["message"]
                changed.add("state")
            elif kind == "finished":
                st.state, st.path = "finished", ev["path"]
                stats = ev["stats"]
                st.dropped, st.late, st.lost = stats["dropped"], stats["late"], stats["lost"]
                self.final_stats = stats
                changed.add("state")
            elif kind == "prompt":
                changed.add("prompt")
            elif kind == "started":
                self.obtained_priority = ev.get("priority", "")
        if self._ring is not None and st.state not in ("finished", "error"):
            s = self._ring.get_status()
            if s["ready"]:
                state = STATES[int(s["state"])]
                if state != st.state:
                    st.state = state
                    changed.add("state")
                if int(s["prompted"]) != st.prompted:
                    changed.add("prompt")
                st.prompted, st.next = int(s["prompted"]), int(s["next"])
                st.takes_done, st.takes_total, st.flagged = int(s["takes_done"]), int(s["takes_total"]), int(s["flagged"])
                st.seconds_left = s["seconds_left"]
                st.dropped, st.late, st.lost = int(s["dropped"]), int(s["late"]), int(s["lost"])
                st.deviation_ms, st.max_deviation_ms = s["deviation_ms"], s["max_deviation_ms"]
                count = int(s["frames"])
                if count != self._last_count:
                    self._last_count = count
                    st.frames = count
                    recent = self._ring.latest(int(min(count, 91)))
                    if len(recent["t"]) > 10:
                        span = recent["t"][-1] - recent["t"][0]
                        st.fps = (len(recent["t"]) - 1) / span if span > 0 else 0.0  # frames per stream second
                    changed.add("frames")
                changed.add("status")
        if self._proc is not None and self._proc.poll() is not None and st.state not in ("finished", "error"):
            st.state = "error"
            st.error = f"the sampler stopped unexpectedly (exit {self._proc.returncode}): {self._stderr_tail()}"
            if self.out_path is not None and self.out_path.exists():
                st.error += f"; run `touche recover {self.out_path}`"
            changed.add("state")
        alive = self.running
        if self._alive and not alive:  # the process has gone (it reports "finished" just before): Start is possible again
            changed.add("state")
        self._alive = alive
        self._notify(changed)
        return changed

    def _stderr_tail(self) -> str:
        try:
            lines = self._stderr_path.read_text(errors="replace").strip().splitlines() if self._stderr_path else []
        except OSError:
            return ""
        return lines[-1] if lines else ""

    def close_ring(self) -> None:
        if self._ring is not None:
            self._ring.close()
            self._ring = None
            self._finalizer()

    def close(self) -> None:
        """Stop the sampler if it runs and release the shared ring."""
        if self.running:
            self.stop()
        if self._proc is not None and self._proc.stdout is not None and self._reader is not None:
            self._reader.join(timeout=2)
        self.poll()
        self.close_ring()


def _read_events(stream, events: queue.Queue) -> None:
    """The sampler's JSON lines into a queue (a function: the thread must not keep the model alive)."""
    for line in stream:
        try:
            events.put(json.loads(line))
        except json.JSONDecodeError:
            continue
    stream.close()


def _cleanup(proc: subprocess.Popen, ring_path: Path) -> None:
    """When a model is dropped without ``close()``: let the sampler finish its file, remove the ring."""
    if proc.poll() is None:
        proc.terminate()  # the sampler ends the session cleanly on SIGTERM
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
    for p in (ring_path, ring_path.with_suffix(".json"), ring_path.with_suffix(".err")):
        p.unlink(missing_ok=True)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 2:
        print("usage: python -m collector.sampler SPEC.json RING", file=sys.stderr)
        return 2
    spec = json.loads(Path(argv[0]).read_text())
    return sampler_main(spec, argv[1])


if __name__ == "__main__":
    sys.exit(main())
