"""The sampler in its own process, through the Qt-free RecordModel: loss mid-take, commands, death."""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest

from collector.record_model import RecordModel
from collector.sampler import SamplerError
from collector.session import SessionConfig, Subject
from touche.data import Dataset, FrameFlag, SegmentFlag


def _wait(model, cond, timeout=60.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        model.poll()
        if cond():
            return True
        time.sleep(0.02)
    raise AssertionError(f"timed out; state {model.status}")


def test_device_lost_mid_take_is_flagged_and_the_session_finishes(tmp_path):
    out = tmp_path / "lost.h5"
    # the first take of seed 0 with classes (3, 6) is pressed around 2.1-2.5 s of stream time
    model = RecordModel(source="simulated", options={"disconnect_at": 2.3, "lost_for_s": 1.0},
                        config=SessionConfig(reps=1, classes=(3, 6), countdown_s=1.0), out_path=out, speed=3.0,
                        priority="normal")
    states = set()
    model.subscribe(lambda m, changed: states.add(m.status.state))
    model.start()
    try:
        _wait(model, lambda: model.status.state == "finished")
    finally:
        model.close()
    assert "lost" in states
    assert model.status.takes_done == 2 and model.status.lost > 0
    with Dataset.open(out) as ds:
        ds.check()
        (s,) = list(ds.streams())
    flags = s.segments["flags"]
    assert flags[0] & SegmentFlag.DEVICE_LOST
    assert (s.frame_flags & FrameFlag.DEVICE_LOST).sum() >= 80
    assert s.segments["prompted"][1] == s.segments["prompted"][0]  # the lost class is asked again


def test_commands_reach_the_sampler_and_a_killed_sampler_is_reported(tmp_path):
    out = tmp_path / "k.h5"
    model = RecordModel(config=SessionConfig(reps=3, countdown_s=0.3), subject=Subject("s02"), out_path=out,
                        speed=2.0, priority="normal")
    with pytest.raises(SamplerError, match="choose the file"):
        RecordModel().start()
    model.start()
    try:
        _wait(model, lambda: model.status.takes_done >= 1)
        model.redo()
        _wait(model, lambda: any(k["flags"] & SegmentFlag.REDO for k in model.takes))
        assert model.status.takes_done == 0 or model.takes[0]["flags"] & SegmentFlag.REDO
        model.pause()
        _wait(model, lambda: model.status.state == "paused")
        model.resume()
        _wait(model, lambda: model.status.state != "paused")
        os.kill(model.pid, signal.SIGKILL)
        _wait(model, lambda: model.status.state == "error", timeout=20)
        assert "touche recover" in model.status.error and str(out) in model.status.error
    finally:
        model.close()
    with pytest.raises(SamplerError, match="already exists"):
        model.start()


def test_a_sampler_whose_gui_died_finishes_the_file_and_exits(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    out = tmp_path / "orphan.h5"
    code = (
        "import sys, time\n"
        "from collector.record_model import RecordModel\n"
        "from collector.session import SessionConfig\n"
        f"m = RecordModel(config=SessionConfig(reps=20), out_path={str(out)!r}, priority='normal')\n"
        "m.start()\n"
        "print(m.pid, m._ring.path, flush=True)\n"
        "time.sleep(60)\n"
    )
    root = Path(__file__).resolve().parents[2]
    gui = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, cwd=root,
                           env=dict(os.environ, PYTHONPATH=str(root)))
    try:
        pid, ring = gui.stdout.readline().split()
        sampler_pid = int(pid)
        time.sleep(2.0)
        gui.kill()
        gui.wait(timeout=10)
        end = time.monotonic() + 20
        while time.monotonic() < end:
            try:
                os.kill(sampler_pid, 0)
            except ProcessLookupError:
                break
            time.sleep(0.1)
        else:
            os.kill(sampler_pid, signal.SIGKILL)
            raise AssertionError("the orphaned sampler kept running")
    finally:
        if gui.poll() is None:
            gui.kill()
        gui.stdout.close()
    with Dataset.open(out) as ds:
        ds.check()
        assert ds.attrs["recording"] == "complete"
    assert not Path(ring).exists()  # the shared ring is not left behind


def test_a_model_dropped_without_close_lets_the_sampler_finish_its_file(tmp_path):
    import gc

    out = tmp_path / "dropped.h5"
    model = RecordModel(config=SessionConfig(reps=20), out_path=out, priority="normal")
    model.start()
    _wait(model, lambda m=model: m.status.frames > 30)
    proc, ring = model._job._proc, model._ring.path
    del model
    gc.collect()
    assert proc.poll() is not None  # the finaliser waited for it
    assert not ring.exists()
    with Dataset.open(out) as ds:
        assert ds.attrs["recording"] == "complete"


def test_the_sampler_records_the_reference_video_beside_the_file(tmp_path):
    import h5py

    from tests.collector.helpers import video_slots

    out = tmp_path / "cam.h5"
    model = RecordModel(config=SessionConfig(reps=20, countdown_s=0.3), out_path=out, priority="normal",
                        max_seconds=2.0)
    model.video = "pattern"  # the test pattern camera, in the sampler's process
    model.start()
    try:
        _wait(model, lambda: model.status.state == "finished")
    finally:
        model.close()
    with Dataset.open(out) as ds:
        ds.check()
        name = ds.names()[0]
    with h5py.File(out) as f:
        video_t = f["streams"][name]["video_t"][()]
        assert f["streams"][name].attrs["video"] == "cam.video.mp4"
    assert 40 <= len(video_t) <= 75 and np.all(np.diff(video_t) > 0) and video_t[0] < 0.05
    assert video_slots(tmp_path / "cam.video.mp4") == list(range(len(video_t)))
