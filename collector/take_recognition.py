"""The model's feedback while recording: the gesture recogniser on the recorded frames, per take.

:class:`TakeRecognition` runs ``touche.runtime.recognizer.GestureRecognizer`` over every frame
of the stream as the file writer (:mod:`collector.file_writer`) reads it, in the writer's
process, never on the sampler's tick path. It publishes the model's class, confidence and
progress of every frame into an optional shared ring (:data:`LIVE_RECOGNITION`, read by the
Record page), and judges each take once the frames past its end have been seen:

- **recognised**: the recogniser fired a *begin* event of the take's class (the paper's event:
  detected while its progress is under 50 %) between ``LEAD_S`` before the press and the release;
- **when**: ``begin_progress``, the take's own progress (linear over the press, as the labels)
  at that begin event: 0.3 means the model knew the strike after 30 % of it;
- otherwise ``class`` names what the model began instead (0: nothing).

The judgements go into the closed file as the stream dataset ``take_recognition``
(:data:`RECOGNITION_DTYPE`, one row per take, see ``datasets/SCHEMA.md``) with the stream
attribute ``recognizer`` (JSON: the run folder and the model's description).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from touche.live import RingLayout, SharedRing

LEAD_S = 0.2  # a begin this long before the press still counts (players start moving before they press)
LIVE_RECOGNITION = RingLayout(columns=(("t", 1), ("label", 1), ("confidence", 1), ("progress", 1)))
RECOGNITION_DTYPE = np.dtype([
    ("start", "<i8"), ("stop", "<i8"), ("prompted", "i1"), ("label", "i1"),
    ("recognised", "i1"),  # 1 yes, 0 no
    ("class", "i1"),  # the class of the begin event that counted (or the first one seen), 0: none
    ("begin", "<i8"),  # frame of that begin event, -1: none
    ("begin_progress", "<f4"),  # the take's progress at the begin event (NaN: none)
    ("model_progress", "<f4"),  # the recogniser's own progress estimate at the begin event
    ("confidence", "<f4"),  # the class probability at the begin event
])


@dataclass
class _Take:
    index: int
    start: int
    stop: int
    prompted: int
    label: int


def judge_take(take: _Take, begins: list[tuple[int, int, float, float]], lead: int) -> dict:
    """The judgement of one take from the begin events ``(frame, class, model progress,
    confidence)`` seen so far (see the module doc)."""
    window = [b for b in begins if take.start - lead <= b[0] < take.stop]
    hit = next((b for b in window if b[1] == take.label), None)
    seen = hit or (window[0] if window else None)
    out = {"index": take.index, "start": take.start, "stop": take.stop, "prompted": take.prompted,
           "label": take.label, "recognised": hit is not None, "class": seen[1] if seen else 0,
           "begin": seen[0] if seen else -1, "begin_progress": None, "model_progress": None, "confidence": None}
    if seen is not None:
        span = max(1, take.stop - take.start - 1)
        out["begin_progress"] = round(float(np.clip((seen[0] - take.start) / span, 0.0, 1.0)), 4)
        out["model_progress"] = round(float(seen[2]), 4)
        out["confidence"] = round(float(seen[3]), 4)
    return out


class TakeRecognition:
    """Frames in (in order), per-take judgements out; see the module doc."""

    def __init__(self, recognizer, *, fps: float, run: str = "", live: SharedRing | None = None) -> None:
        self.recognizer = recognizer
        self.fps = float(fps)
        self.run = run
        self.live = live
        self.lead = int(round(LEAD_S * self.fps))
        self.settle = int(recognizer.events.config.hold_frames) + 1  # frames after the release before judging
        self.frames = 0
        self._begins: list[tuple[int, int, float, float]] = []
        self._pending: list[_Take] = []
        self.results: list[dict] = []

    @classmethod
    def load(cls, run_dir: str | os.PathLike, *, fps: float, live: dict | None = None) -> TakeRecognition:
        """From a run folder; ``live`` ({"path", "rows"}) names the ring to publish frames into."""
        from touche.runtime.recognizer import GestureRecognizer

        rec = GestureRecognizer.load(run_dir)
        pose = np.array([0.0, 1.6, 0.0, 0.0, 0.0, 0.0, 1.0])
        rec.update(pose, pose, pose)  # compile the kernels now, not during the first take
        rec.reset()
        ring = SharedRing(live["path"], LIVE_RECOGNITION, int(live["rows"])) if live else None
        return cls(rec, fps=fps, run=str(Path(run_dir).resolve()), live=ring)

    def add_take(self, index: int, start: int, stop: int, prompted: int, label: int) -> None:
        self._pending.append(_Take(int(index), int(start), int(stop), int(prompted), int(label)))

    def feed(self, i0: int, cols: dict[str, np.ndarray]) -> list[dict]:
        """Frames ``i0 ..`` (the recorder's columns); returns the takes judged now."""
        k = len(cols["t"])
        out = np.zeros((k, 3))
        for r in range(k):
            rec = self.recognizer.update(cols["head"][r], cols["left"][r], cols["right"][r])
            out[r] = rec.label, rec.probs[rec.label], rec.progress
            for ev in rec.events:
                if ev.kind == "begin":
                    self._begins.append((i0 + r, int(ev.label), float(ev.progress), float(ev.confidence)))
        self.frames = i0 + k
        if self.live is not None:
            self.live.write(i0, {"t": cols["t"], "label": out[:, 0], "confidence": out[:, 1], "progress": out[:, 2]})
        return self._judge(self.frames)

    def _judge(self, seen: int) -> list[dict]:
        ready = [k for k in self._pending if k.stop + self.settle <= seen]
        if not ready:
            return []
        self._pending = [k for k in self._pending if k.stop + self.settle > seen]
        judged = [judge_take(k, self._begins, self.lead) for k in ready]
        self.results.extend(judged)
        oldest = min((k.start for k in self._pending), default=seen) - self.lead
        self._begins = [b for b in self._begins if b[0] >= oldest]  # only what a pending take may need
        return judged

    def finish(self, frames: int) -> list[dict]:
        """Judge the takes left (the recording ended) with what was seen."""
        return self._judge(max(frames, max((k.stop for k in self._pending), default=0) + self.settle))

    def table(self) -> np.ndarray:
        rows = np.zeros(len(self.results), RECOGNITION_DTYPE)
        for i, r in enumerate(sorted(self.results, key=lambda r: r["index"])):
            nan = float("nan")
            rows[i] = (r["start"], r["stop"], r["prompted"], r["label"], int(r["recognised"]), r["class"], r["begin"],
                       nan if r["begin_progress"] is None else r["begin_progress"],
                       nan if r["model_progress"] is None else r["model_progress"],
                       nan if r["confidence"] is None else r["confidence"])
        return rows

    def write(self, path: str | os.PathLike, stream: str) -> None:
        """Store the judgements in the closed file (``take_recognition`` + ``recognizer``)."""
        import h5py

        with h5py.File(path, "r+") as f:
            g = f["streams"][stream]
            if "take_recognition" in g:
                del g["take_recognition"]
            g.create_dataset("take_recognition", data=self.table())
            meta = self.recognizer.meta
            g.attrs["recognizer"] = json.dumps({"run": self.run, "model": meta.get("model", ""),
                                                "events": self.recognizer.describe()["events"]})

    def close(self) -> None:
        if self.live is not None:
            self.live.close()
