"""Shared checks for the collector tests: the blade's motion seen from the player."""

from __future__ import annotations

import numpy as np

from touche.data import GestureStream
from touche.data.schema import CLASS_DIRECTIONS
from touche.geometry import blade_from_controller, head_reference_frames, invert_pose, smoothing_alpha, transform_points


def segment_directions(stream: GestureStream, blade_m: float = 1.0) -> np.ndarray:
    """(M,) cosine between each segment's blade-tip displacement in the player's view plane
    (the smoothed head frame: +X right, +Y up) and its class direction, from the poses only."""
    upper = stream.right if stream.handedness == "right" else stream.left
    tip = blade_from_controller(upper, blade_m)[:, 0]
    ref = head_reference_frames(stream.head, smoothing_alpha(1.0, stream.fps))
    local = transform_points(invert_pose(ref), tip)
    out = []
    for seg in stream.segments:
        d = local[int(seg["stop"]) - 1] - local[int(seg["start"])]
        v = d[:2] / max(np.linalg.norm(d[:2]), 1e-9)
        out.append(float(np.dot(v, CLASS_DIRECTIONS[int(seg["label"])])))
    return np.array(out)


def follows_schema(stream: GestureStream) -> None:
    """Labels and progress exactly as schema v1 derives them from the segment table."""
    assert stream.problems() == []
    label = np.zeros(stream.n_frames, np.int8)
    progress = np.zeros(stream.n_frames, np.float32)
    for seg in stream.segments:
        a, b = int(seg["start"]), int(seg["stop"])
        label[a:b] = seg["label"]
        progress[a:b] = np.linspace(0.0, 1.0, b - a) if b - a > 1 else 1.0
    np.testing.assert_array_equal(stream.label, label)
    np.testing.assert_allclose(stream.progress, progress, atol=1e-6)


def video_slots(path) -> list[int]:
    """The test pattern's slot shown by every frame of a video file, in order."""
    import cv2

    from collector.video import read_pattern

    cap = cv2.VideoCapture(str(path))
    slots = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        slots.append(read_pattern(frame))
    cap.release()
    return slots
