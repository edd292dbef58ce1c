"""Webcam reference video with a fake frame source: an mp4v file and its frame-to-time map."""

from __future__ import annotations

import time

import cv2
import numpy as np
import pytest

from collector.devices.base import DeviceUnavailable
from collector.devices.simulated import SimulatedDevice
from collector.recorder import record_to_file
from collector.session import Session, SessionConfig
from collector.video import VideoRecorder, video_path_for
from tests.collector.helpers import video_slots
from touche.data import Dataset


class FakeCamera:
    """Numbered frames at ~60 Hz: frame k shows k in binary as eight black/white bars."""

    def __init__(self, n=1000):
        self.k = 0
        self.n = n
        self.released = False

    def read(self):
        if self.k >= self.n:
            return False, None
        time.sleep(1 / 60)
        frame = np.zeros((48, 64, 3), np.uint8)
        for bit in range(8):
            if self.k >> bit & 1:
                frame[:, 8 * bit : 8 * bit + 8] = 255
        self.k += 1
        return True, frame

    def release(self):
        self.released = True


def test_video_beside_a_recording_with_its_time_map(tmp_path):
    out = tmp_path / "v.h5"
    cam = FakeCamera()
    video = VideoRecorder(video_path_for(out), cam, fps=60.0)
    session = Session(config=SessionConfig(reps=1, countdown_s=0.2))
    record_to_file(SimulatedDevice(seed=0), session, out, name="v", max_seconds=1.0, video=video)
    with Dataset.open(out) as ds:
        ds.check()
        s = ds.read_stream("v")
        g = ds.h5["streams"]["v"]
        video_t = g["video_t"][()]
        assert g.attrs["video"] == "v.video.mp4"
    assert cam.released
    assert s.attrs["video"] == "v.video.mp4"
    assert 20 < len(video_t) < 100 and np.all(np.diff(video_t) > 0)
    # the first frame was grabbed before the sampler started, the last one around its end
    assert -1.0 < video_t[0] <= 0.05 and 0.8 < video_t[-1] < 1.6
    cap = cv2.VideoCapture(str(tmp_path / "v.video.mp4"))
    code = int(cap.get(cv2.CAP_PROP_FOURCC))
    fourcc = "".join(chr((code >> (8 * i)) & 0xFF) for i in range(4)).lower()
    assert fourcc in ("mp4v", "fmp4")  # MPEG-4 part 2; FFmpeg reads it back as FMP4
    n = 0
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        bars = [frame[8:40, 8 * b + 2 : 8 * b + 6].mean() > 128 for b in range(8)]
        assert sum(int(on) << b for b, on in enumerate(bars)) == n  # frame n is the n-th grabbed
        n += 1
    cap.release()
    assert n == len(video_t)


def test_missing_camera_is_unavailable_with_the_reason(tmp_path):
    class Dead:
        def read(self):
            return False, None

        def release(self):
            pass

    with pytest.raises(DeviceUnavailable, match="gives no image"):
        VideoRecorder(tmp_path / "x.mp4", Dead()).start()


def test_the_frame_to_stream_map_holds_across_a_dropped_camera_frame(tmp_path):
    from collector.video import PatternCamera
    from labeler.edits import EditSession
    from labeler.video import video_index

    out = tmp_path / "d.h5"
    cam = PatternCamera(30.0, drop=(10,))  # the camera misses its 11th frame
    video = VideoRecorder(video_path_for(out), cam, fps=30.0)
    session = Session(config=SessionConfig(reps=1, countdown_s=0.2))
    record_to_file(SimulatedDevice(seed=0), session, out, name="d", max_seconds=1.5, video=video)
    with EditSession(out) as s:
        index = video_index(s, "d")
    video_t = index.times
    assert cam.slots[:12] == [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12] and len(video_t) == len(cam.slots)
    dt = np.diff(video_t)
    assert 1.6 / 30 < dt[9] < 2.6 / 30  # frames 9 and 10 of the file are two periods apart
    assert np.median(dt) == pytest.approx(1 / 30, abs=0.004)
    # in the gap the last frame taken is still shown; after it the map is not off by one
    gap = (video_t[9] + video_t[10]) / 2
    assert index.frame_at(gap) == 9 and index.frame_at(video_t[10] + 0.001) == 10
    assert index.frame_at(video_t[10] - 0.001) == 9
    constant_rate = round((video_t[10] + 0.001 - video_t[0]) * 30)
    assert constant_rate != 10  # what a frame-count-times-rate map would show instead
    assert video_slots(index.path) == cam.slots  # file frame k is the k-th frame the camera gave
