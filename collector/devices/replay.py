"""``replay``: plays a recorded gestures stream back as if it were live (real time or faster).

Each read returns the recorded frame at (or just before) the sampler's stream time; the
recorder's clock sets the speed (``touche record --speed 4`` plays four times faster). The
recorded segment table is the ground truth of each take (``annotate``), so a replayed press is
labelled with the class that was struck when it was recorded, and it gives the session its
prompts (``prompt_script``): each recorded take is prompted with the class asked when it was
recorded, from ``PROMPT_LEAD_S`` before its press until its release, so the prompts follow the
replayed segments. When the stream ends the device reports ``finished`` and the recorder stops.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from collector.devices.base import DeviceUnavailable, Sample
from touche.data import Dataset, DatasetError, GestureStream

DESCRIPTION = "plays a recorded gestures file back as if live"
PROMPT_LEAD_S = 0.5  # a replayed take's prompt shows this long before its press


def get_backend() -> type[ReplayDevice]:
    return ReplayDevice


def unavailable_reason() -> str:
    return ""


class ReplayDevice:
    name = "replay"

    def __init__(self, path: str | os.PathLike | None = None, stream: str | None = None, *,
                 data: GestureStream | None = None, loop: bool = False) -> None:
        if data is None and path is None:
            raise DeviceUnavailable("replay needs a gestures file to play")
        self.path = Path(path) if path is not None else None
        self.stream_name = stream
        self.loop = loop
        self._data = data
        self.finished = False

    def open(self) -> None:
        if self._data is None:
            try:
                with Dataset.open(self.path, kind="gestures") as ds:
                    names = ds.names()
                    if not names:
                        raise DeviceUnavailable(f"{self.path}: has no stream to replay")
                    name = self.stream_name or names[0]
                    if name not in names:
                        raise DeviceUnavailable(f"{self.path}: has no stream {name!r} (streams: {', '.join(names)})")
                    self._data = ds.read_stream(name)
            except DatasetError as e:
                raise DeviceUnavailable(str(e)) from None
        if self._data.n_frames == 0:
            raise DeviceUnavailable(f"stream {self._data.name!r} has no frames")
        self.finished = False

    def close(self) -> None:
        pass

    @property
    def duration(self) -> float:
        return float(self._data.t[-1]) if self._data is not None else 0.0

    def _index(self, ts: np.ndarray) -> np.ndarray:
        d = self._data
        if self.loop:
            ts = np.mod(ts, d.t[-1] + 1.0 / d.fps)
        elif ts[-1] > d.t[-1]:
            self.finished = True
        return np.clip(np.searchsorted(d.t, ts, side="right") - 1, 0, d.n_frames - 1)

    def read_many(self, ts) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        ts = np.atleast_1d(np.asarray(ts, dtype=np.float64))
        i = self._index(ts)
        d = self._data
        poses = np.stack([d.head[i], d.left[i], d.right[i]], axis=1).astype(np.float64)
        return poses, d.tracked[i], d.button[i]

    def read(self, t: float) -> Sample:
        poses, tracked, button = self.read_many([t])
        return Sample(t=float(t), poses=poses[0], tracked=tracked[0], button=bool(button[0]))

    def prompt_script(self) -> list[tuple[float, float, int]]:
        """``(t_show, t_hide, class)`` per recorded take, in stream seconds (see the module doc);
        none when looping (the times repeat)."""
        d = self._data
        if d is None or self.loop:
            return []
        out: list[tuple[float, float, int]] = []
        last = -np.inf
        end = float(d.t[-1]) + 1.0 / d.fps
        for s in d.segments:
            press = float(d.t[int(s["start"])])
            release = float(d.t[int(s["stop"])]) if int(s["stop"]) < d.n_frames else end
            out.append((max(last, press - PROMPT_LEAD_S), release + 0.5 / d.fps, int(s["prompted"] or s["label"])))
            last = release
        return out

    def annotate(self, t_start: float, t_stop: float) -> tuple[int, int] | None:
        """The recorded class of the segment that this press replays (flags are not carried over)."""
        d = self._data
        if d is None or not len(d.segments):
            return None
        i0, i1 = self._index(np.array([t_start, t_stop]))
        seg = d.segments
        overlap = np.minimum(seg["stop"], i1 + 1) - np.maximum(seg["start"], i0)
        best = int(np.argmax(overlap))
        return (int(seg["label"][best]), 0) if overlap[best] > 0 else None
