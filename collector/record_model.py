"""``RecordModel``: the Qt-free model of a recording, which the Record page views.

It holds the choices (device, subject, protocol, file, and optionally a gesture recogniser run),
starts the sampler (:func:`collector.sampler.record`) as a background job, reads the job's
shared rings and events on ``poll()`` (from the view's timer), keeps the counters and the
recogniser's judgement of each take, and tells subscribers what changed.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from collector.sampler import RING, SamplerError
from collector.session import REPEAT_FLAGS, STATES, SessionConfig, Subject
from collector.take_recognition import LIVE_RECOGNITION
from touche.data import CLASSES, SegmentFlag
from touche.data.names import check_name
from touche.live import Job, SharedRing, new_ring_path
from touche.observers import Observers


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
    model_label: int = 0  # the recogniser's class at the latest frame it saw (with a run loaded)
    model_confidence: float = 0.0
    model_progress: float = 0.0


@dataclasses.dataclass
class ClassScore:
    """Per class, the good takes judged so far and how many the recogniser recognised."""

    label: int
    takes: int = 0
    recognised: int = 0
    begin_progress: float = float("nan")  # mean progress of the take at the begin event, of those recognised

    @property
    def name(self) -> str:
        return CLASSES[self.label]

    @property
    def rate(self) -> float:
        return self.recognised / self.takes if self.takes else float("nan")


class RecordModel:
    """Qt-free model of a recording: device choice, subject, protocol, the sampler and its counters.

    Views call :meth:`subscribe` with a callback ``f(model, changed: set[str])``; ``changed``
    names what moved: ``"status"``, ``"frames"``, ``"take"``, ``"recognition"``, ``"prompt"``,
    ``"state"``, and the choices ``"source"``, ``"subject"``, ``"config"``, ``"recognizer"``.
    Each take (``takes``) is the sampler's event (``index``, ``start``, ``stop``, ``prompted``,
    ``label``, ``flags``) and, once the recogniser has judged it, its judgement
    (``recognised``, ``class``, ``begin``, ``begin_progress``, ...; see
    :mod:`collector.take_recognition`).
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
        self.recognizer: str | None = None  # a gesture recogniser run folder judging each take
        self.video: str | None = None  # reference video: a camera index ("0"), "pattern" (generated) or None
        self._live: SharedRing | None = None
        self._observers = Observers()  # called with (model, changed fields)
        self._job: Job | None = None
        self._ring: SharedRing | None = None
        self._last_count = 0
        self._alive = False  # the sampler process ran at the last poll

    # --- observers -----------------------------------------------------------------------------
    def subscribe(self, callback: Callable[[RecordModel, set[str]], None]) -> None:
        self._observers.add(callback)

    def _notify(self, changed: set[str]) -> None:
        if changed:
            self._observers.notify(self, changed)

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

    def set_recognizer(self, run_dir: str | os.PathLike | None) -> None:
        """Judge every take with the gesture recogniser of ``run_dir`` (None: no feedback).
        A folder that holds no usable recogniser raises its one-line ``BundleError`` here."""
        if run_dir:
            from touche.runtime.recognizer import GestureRecognizer

            GestureRecognizer.load(run_dir)
        self.recognizer = str(run_dir) if run_dir else None
        self._notify({"recognizer"})

    @property
    def running(self) -> bool:
        """The sampler process is alive (it reports "finished" just before it exits)."""
        return self._job is not None and self._job.running

    @property
    def pid(self) -> int | None:
        return None if self._job is None else self._job.pid

    def spec(self) -> dict[str, Any]:
        """The arguments of :func:`collector.sampler.record` (JSON), less the ring."""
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
            "recognizer": self.recognizer, "video": {"camera": self.video} if self.video else None,
        }

    # --- running -------------------------------------------------------------------------------
    def start(self) -> None:
        if self.running:
            raise SamplerError("a recording is already running")
        if self.out_path is None:
            raise SamplerError("choose the file to record into first")
        if self.out_path.exists() and not self.overwrite:
            raise SamplerError(f"{self.out_path}: already exists: choose another file")
        check_name(self.subject.name, "subject")  # refused now, before a session is recorded
        self.close_ring()
        ring_path = new_ring_path("record")
        self._ring = SharedRing(ring_path, RING, self.rows, create=True)
        spec = {**self.spec(), "ring": str(ring_path)}
        if self.recognizer:
            self._live = SharedRing(new_ring_path("recognition"), LIVE_RECOGNITION, self.rows, create=True)
            spec["live"] = {"path": str(self._live.path), "rows": self.rows}
        self._job = Job("collector.sampler:record", spec, name="sampler").start()
        self.takes = []
        self.final_stats = None
        self._last_count = 0
        self.status = RecordStatus(state="starting", takes_total=len(self.config.classes) * self.config.reps,
                                   path=str(self.out_path))
        self._alive = True
        self._notify({"state", "status"})

    def command(self, name: str) -> None:
        if self._job is not None:
            self._job.send(name)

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
            if not self._job.wait(wait):
                self._job.close(timeout=5)
        self.poll()

    def wait(self, timeout: float) -> bool:
        """Wait for the sampler to end by itself (session done); True when it did."""
        if self._job is None:
            return True
        if not self._job.wait(timeout):
            return False
        self.poll()
        return True

    def latest(self, n: int = 1) -> dict[str, np.ndarray] | None:
        return self._ring.latest(n) if self._ring is not None else None

    def latest_recognition(self, n: int = 1) -> dict[str, np.ndarray] | None:
        """The recogniser's last ``n`` frames (``t``, ``label``, ``confidence``, ``progress``)."""
        return self._live.latest(n) if self._live is not None else None

    def class_scores(self) -> list[ClassScore]:
        """Per class 1..8: the good takes judged so far, recognised how often and how early."""
        scores = [ClassScore(c) for c in range(1, len(CLASSES))]
        early: dict[int, list[float]] = {}
        for k in self.takes:
            if "recognised" not in k or k["flags"] & (REPEAT_FLAGS | SegmentFlag.REDO):
                continue
            sc = scores[k["label"] - 1]
            sc.takes += 1
            if k["recognised"]:
                sc.recognised += 1
                early.setdefault(k["label"], []).append(k["begin_progress"])
        for sc in scores:
            if sc.label in early:
                sc.begin_progress = float(np.mean(early[sc.label]))
        return scores

    def poll(self) -> set[str]:
        """Read the ring and the sampler's events; notify subscribers; returns what changed."""
        changed: set[str] = set()
        if self._job is not None:
            for ev in self._job.poll():
                changed |= self._on_event(ev)
        if self._ring is not None and self.status.state not in ("finished", "error"):
            changed |= self._read_ring()
        alive = self.running
        if self._alive and not alive:  # the process has gone (it reports "finished" just before): Start is possible again
            changed.add("state")
        self._alive = alive
        self._notify(changed)
        return changed

    def _on_event(self, ev: dict) -> set[str]:
        st, kind = self.status, ev["type"]
        if kind == "take":
            self.takes.append(ev)
            return {"take"}
        if kind == "flags":
            for k in self.takes:
                if k["index"] == ev["index"]:
                    k["flags"] = ev["flags"]
            return {"take"}
        if kind == "recognition":
            for k in self.takes:
                if k["index"] == ev["index"]:
                    k.update({key: v for key, v in ev.items() if key not in ("type", "flags")})
            return {"recognition", "take"}
        if kind == "prompt":
            return {"prompt"}
        if kind == "sampling":
            self.obtained_priority = ev.get("priority", "")
        elif kind == "result":
            v = ev["value"]
            st.state, st.path, self.final_stats = "finished", v["path"], v["stats"]
            st.dropped, st.late, st.lost = v["stats"]["dropped"], v["stats"]["late"], v["stats"]["lost"]
            return {"state"}
        elif kind == "error" and st.state != "error":
            st.state, st.error = "error", ev["message"]
            if "stopped unexpectedly" in st.error and self.out_path is not None and self.out_path.exists():
                st.error += f"; run `touche recover {self.out_path}`"
            return {"state"}
        return set()

    def _read_ring(self) -> set[str]:
        s, st = self._ring.status(), self.status
        if not s["ready"]:
            return set()
        changed = {"status"}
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
        count = self._ring.count
        if count != self._last_count:
            self._last_count = st.frames = count
            recent = self._ring.latest(int(min(count, 91)))
            if len(recent["t"]) > 10:
                span = recent["t"][-1] - recent["t"][0]
                st.fps = (len(recent["t"]) - 1) / span if span > 0 else 0.0  # frames per stream second
            changed.add("frames")
            if self._live is not None and self._live.count:
                rec = self._live.latest(1)
                st.model_label = int(rec["label"][-1])
                st.model_confidence, st.model_progress = float(rec["confidence"][-1]), float(rec["progress"][-1])
        return changed

    def close_ring(self) -> None:
        for ring in (self._ring, self._live):
            if ring is not None:
                ring.unlink()
        self._ring = self._live = None

    def close(self) -> None:
        """Stop the sampler if it runs and release the shared ring."""
        if self.running:
            self.stop()
        if self._job is not None:
            self._job.close()
        self.poll()
        self.close_ring()
