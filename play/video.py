"""A recorded fight as an MP4 video (opencv, ``mp4v``), made with no display at all.

The fight is drawn by :mod:`play.render` at ``fps`` frames per second (30 by default, every
third 90 Hz frame; the frame count is ``ceil(N / (90 / fps))`` for N recorded frames). The file
is written beside the target and renamed into place when complete, so a killed render leaves
no half video under the target's name.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from pathlib import Path

import cv2

from play.render import VIEWS, FrameDrawer, camera_for
from touche import ToucheError
from touche.data import atomic
from touche.data.fight import FightRecording

FOURCC = "mp4v"


def video_frames(rec: FightRecording, fps: float) -> int:
    """How many video frames :func:`render_video` writes for ``rec`` at ``fps``."""
    return math.ceil(rec.n_frames / _stride(rec, fps))


def _stride(rec: FightRecording, fps: float) -> int:
    stride = rec.fps / fps
    if fps <= 0 or abs(stride - round(stride)) > 1e-6:
        raise ToucheError(f"video fps {fps:g} must divide the fight's {rec.fps:g} Hz (30, 45 or 90)")
    return int(round(stride))


def render_video(rec: FightRecording, path: str | os.PathLike, *, view: str = "player", fps: float = 30.0,
                 size: tuple[int, int] = (960, 540), progress: Callable[[int, int], None] | None = None) -> dict:
    """Write ``rec`` as an MP4 at ``path``; returns ``{"path", "frames", "fps", "view", "size"}``."""
    if view not in VIEWS:
        raise ToucheError(f"--view must be one of {', '.join(VIEWS)}, not {view!r}")
    if rec.n_frames == 0:
        raise ToucheError("the fight has no frames to render")
    path = Path(path)
    stride = _stride(rec, fps)
    path.parent.mkdir(parents=True, exist_ok=True)
    temp = path.with_name(f".{path.stem}.tmp-{os.getpid()}{path.suffix or '.mp4'}")  # opencv picks the container by suffix
    width, height = size
    writer = cv2.VideoWriter(str(temp), cv2.VideoWriter_fourcc(*FOURCC), float(fps), (width, height))
    if not writer.isOpened():
        raise ToucheError(f"{path}: opencv cannot write an {FOURCC} video here")
    drawer = FrameDrawer(rec, width, height)
    fixed = camera_for("side", rec, 0, width, height) if view == "side" else None
    n = 0
    try:
        for i in range(0, rec.n_frames, stride):
            cam = fixed or camera_for(view, rec, i, width, height)
            writer.write(drawer.draw(i, cam, view))
            n += 1
            if progress is not None:
                progress(n, video_frames(rec, fps))
    except BaseException:
        writer.release()
        temp.unlink(missing_ok=True)
        raise
    writer.release()
    atomic.commit(temp, path)
    return {"path": str(path), "frames": n, "fps": fps, "view": view, "size": [width, height]}
