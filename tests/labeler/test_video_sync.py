"""The webcam reference video end to end: recorded through a camera made of code (one frame
dropped), written by the recorder, and shown in sync on the Label page."""

from __future__ import annotations

import numpy as np
import pytest

from collector.devices.simulated import SimulatedDevice
from collector.recorder import record_to_file
from collector.session import Session, SessionConfig
from collector.video import PatternCamera, VideoRecorder, read_pattern, video_path_for
from tests.labeler.test_window import open_window

pytestmark = pytest.mark.qt_log_ignore("propagateSizeHints")  # the offscreen platform's limitation


def test_the_label_page_shows_the_frame_of_each_moment_across_a_dropped_camera_frame(qtbot, tmp_path):
    out = tmp_path / "v.h5"
    cam = PatternCamera(30.0, drop=(20,))
    video = VideoRecorder(video_path_for(out), cam, fps=30.0)
    record_to_file(SimulatedDevice(seed=1), Session(config=SessionConfig(reps=1, countdown_s=0.2)), out, name="v",
                   max_seconds=2.5, video=video)
    w = open_window(qtbot, out)
    pane, m = w.video, w.model
    times = w.session.read("v", "t")
    video_t = pane._index.times
    assert len(video_t) == len(cam.slots) and 19 in cam.slots and 20 not in cam.slots

    def check(frame: int) -> None:
        m.set_playhead(frame)
        t = times[frame]
        k = pane.shown
        assert k == int(np.searchsorted(video_t, t, side="right")) - 1
        assert video_t[k] <= t and (k + 1 == len(video_t) or t < video_t[k + 1])  # the last frame taken by t
        assert read_pattern(pane.frame_rgb[..., ::-1]) == cam.slots[k]  # and that frame's pixels are shown

    gap = int(np.searchsorted(cam.slots, 21))  # file index of the first frame after the drop
    in_gap = np.flatnonzero((times > video_t[gap - 1]) & (times < video_t[gap]))
    assert len(in_gap) >= 4  # the drop left ~2 camera periods between two file frames
    for f in [*in_gap[::2], in_gap[-1] + 1, 5, len(times) - 1, int(in_gap[0]) - 30, 100, 60]:  # forward and back
        check(int(f))
    # playing, the video follows
    m.set_playhead(0)
    w.toggle_play()
    qtbot.wait(700)
    w.toggle_play()
    check(m.playhead)
