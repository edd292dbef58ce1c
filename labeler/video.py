"""The reference video of a stream: its file and the frame-to-time map (Qt-free, no decoding).

The collector stores, for a webcam recording, a per-stream dataset ``video_t`` (stream time of
each video frame, seconds) and an attribute ``video`` (file name relative to the ``.h5``).
``VideoIndex.frame_at(t)`` is the video frame shown at stream time ``t``: the last frame
taken at or before ``t`` (-1 before the first one).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from labeler.edits import EditSession


@dataclass(frozen=True)
class VideoIndex:
    path: Path
    times: np.ndarray  # (V,) stream time of each video frame

    def frame_at(self, t: float) -> int:
        return int(np.searchsorted(self.times, t, side="right")) - 1

    @property
    def n_frames(self) -> int:
        return int(self.times.shape[0])


def video_index(session: EditSession, stream: str) -> VideoIndex | None:
    """The stream's reference video, or ``None`` when it has none (or the file is gone)."""
    if session.kind != "gestures" or not session.has_field(stream, "video_t"):
        return None
    st = session.state(stream)
    name = st.attrs.get("video")
    if not name:
        return None
    path = (session.path.parent / str(name)).resolve()
    if not path.is_file():
        return None
    g = session.dataset.h5["streams"][stream]
    times = np.asarray(g["video_t"][()], dtype=np.float64)
    if st.offset:  # a trim not yet saved: the stream's clock starts at the first kept frame
        times = times - float(g["t"][st.offset])
    return VideoIndex(path, times)
