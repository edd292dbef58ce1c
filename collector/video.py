"""Webcam reference video beside a recording (optional, with opencv).

A thread grabs frames from the room camera and writes them to ``NAME.video.mp4`` (codec
``mp4v``) next to the ``.h5``, noting the sampler's clock time of each frame. When the
recording closes, :func:`attach_video` stores the map in the stream (schema v1 extension,
see ``docs/collector.md``): the dataset ``video_t`` (float64, (V,): stream time in seconds of
each video frame, frame 0 of the stream is t = 0) and the attribute ``video`` (the video's
file name relative to the ``.h5``). A curator's viewer shows video frame
``searchsorted(video_t, t, "right") - 1`` at stream time ``t``.

opencv is imported only here and only when a video is asked for; without it, or without a
camera, :class:`VideoRecorder` raises ``DeviceUnavailable`` with the reason.

:class:`PatternCamera` is a camera made of code (``--video pattern``, the Record page's
"test pattern"): each frame shows its capture slot as bars that :func:`read_pattern` reads
back, so a recording's video can be checked end to end without a camera, dropped frames
included (``drop``).
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np

from collector.devices.base import DeviceUnavailable

FOURCC = "mp4v"


def _cv2():
    try:
        import cv2
    except ImportError as e:
        raise DeviceUnavailable(f"webcam video needs opencv (opencv-contrib-python-headless): {e}") from None
    return cv2


class VideoRecorder:
    """Record frames from ``source`` (a camera index, or any object with ``read() -> (ok, frame)``
    and ``release()``) into ``path``, timing each frame on the sampler's clock."""

    def __init__(self, path: str | os.PathLike, source=0, *, fps: float = 30.0, max_frames: int | None = None) -> None:
        self.path = Path(path)
        self.source = source
        self.fps = float(fps)
        self.max_frames = max_frames
        self.times: list[float] = []
        self.error = ""
        self._cap = None
        self._writer = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    def _open_capture(self):
        if hasattr(self.source, "read"):
            return self.source
        cv2 = _cv2()
        cap = cv2.VideoCapture(int(self.source))
        if not cap.isOpened():
            raise DeviceUnavailable(f"camera {self.source} cannot be opened (none attached, or busy)")
        return cap

    def start(self, clock: Callable[[], float] = time.monotonic) -> None:
        cv2 = _cv2()
        self._cap = self._open_capture()
        ok, frame = self._cap.read()
        taken = clock()  # the frame's time, before the writer is set up
        if not ok or frame is None:
            self._cap.release()
            raise DeviceUnavailable(f"camera {self.source} gives no image")
        h, w = frame.shape[:2]
        self._writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*FOURCC), self.fps, (w, h))
        if not self._writer.isOpened():
            self._cap.release()
            raise DeviceUnavailable(f"{self.path}: cannot write {FOURCC} video")
        self._first = (frame, taken)
        self._thread = threading.Thread(target=self._run, args=(clock,), name="webcam", daemon=True)
        self._thread.start()

    def _run(self, clock) -> None:
        frame, t = self._first
        try:
            while True:
                self._writer.write(frame)
                self.times.append(t)
                if self._stop.is_set() or (self.max_frames and len(self.times) >= self.max_frames):
                    break
                ok, frame = self._cap.read()
                t = clock()
                if not ok or frame is None:
                    self.error = "the camera stopped giving images"
                    break
        finally:
            self._writer.release()
            self._cap.release()

    def stop(self) -> np.ndarray:
        """Stop and return the clock time of every written frame (V,)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        return np.array(self.times, dtype=np.float64)


PATTERN_BITS = 12  # slots up to 4095 (over two minutes at 30 fps) before the numbers wrap


class PatternCamera:
    """Frames made in code, delivered at ``fps`` in real time like a camera: frame ``slot``
    shows ``slot`` in binary as bars across the top (white is 1, lowest bit left) and as text.
    Slots in ``drop`` are never delivered (the camera missed them); ``slots`` lists the ones
    that were, in order."""

    def __init__(self, fps: float = 30.0, size: tuple[int, int] = (320, 240), drop=()) -> None:
        self.fps = float(fps)
        self.size = size
        self.drop = {int(k) for k in drop}
        self.slots: list[int] = []
        self._slot = 0
        self._t0: float | None = None

    def read(self) -> tuple[bool, np.ndarray]:
        if self._t0 is None:
            self._t0 = time.monotonic()
        while self._slot in self.drop:
            self._slot += 1
        wait = self._t0 + self._slot / self.fps - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        frame = pattern_frame(self._slot % (1 << PATTERN_BITS), self.size)
        self.slots.append(self._slot)
        self._slot += 1
        return True, frame

    def release(self) -> None:
        pass


def pattern_frame(slot: int, size: tuple[int, int] = (320, 240)) -> np.ndarray:
    """The test pattern of ``slot`` (BGR, (h, w, 3) uint8)."""
    w, h = size
    frame = np.full((h, w, 3), 40, np.uint8)
    bar = w // PATTERN_BITS
    for bit in range(PATTERN_BITS):
        frame[: h // 2, bit * bar : (bit + 1) * bar] = 255 if slot >> bit & 1 else 0
    cv2 = _cv2()
    cv2.putText(frame, f"frame {slot}", (8, h - 24), cv2.FONT_HERSHEY_SIMPLEX, 0.9, (80, 230, 120), 2)
    return frame


def read_pattern(frame: np.ndarray) -> int:
    """The slot a :func:`pattern_frame` shows (read from the middle of each bar, after compression)."""
    h, w = frame.shape[:2]
    bar = w // PATTERN_BITS
    rows = frame[h // 8 : 3 * h // 8]
    on = [rows[:, b * bar + bar // 4 : (b + 1) * bar - bar // 4].mean() > 128 for b in range(PATTERN_BITS)]
    return sum(int(v) << b for b, v in enumerate(on))


def video_path_for(h5_path: str | os.PathLike) -> Path:
    p = Path(h5_path)
    return p.with_name(p.stem + ".video.mp4")


def start_video_for(h5_path: str | os.PathLike, camera) -> VideoRecorder:
    """A recorder for ``NAME.video.mp4`` beside ``h5_path``. ``camera``: a camera index, "pattern"
    (:class:`PatternCamera`), or a spec ``{"camera": ..., "fps": ..., "drop": [...]}``."""
    spec = camera if isinstance(camera, dict) else {"camera": camera}
    cam, fps = spec["camera"], float(spec.get("fps", 30.0))
    if str(cam) == "pattern":
        cam = PatternCamera(fps, drop=spec.get("drop", ()))
    elif str(cam).isdigit():
        cam = int(cam)
    return VideoRecorder(video_path_for(h5_path), cam, fps=fps)


def attach_video(h5_path: str | os.PathLike, stream: str, video_path: str | os.PathLike, video_t) -> None:
    """Store the frame-to-stream-time map in a closed gestures file (``video_t`` + ``video``)."""
    h5_path, video_path = Path(h5_path), Path(video_path)
    video_t = np.asarray(video_t, dtype=np.float64).reshape(-1)
    with h5py.File(h5_path, "r+") as f:
        g = f["streams"][stream]
        if "video_t" in g:
            del g["video_t"]
        g.create_dataset("video_t", data=video_t)
        g.attrs["video"] = os.path.relpath(video_path, h5_path.parent)
