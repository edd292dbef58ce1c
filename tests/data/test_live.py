"""The crash-safe writer: a writer killed with kill -9 keeps every flushed frame."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import h5py
import numpy as np

from touche.data import Dataset, LiveStreamWriter, SegmentFlag, recover

POSE = np.array([0, 1.7, 0, 0, 0, 0, 1.0])


def test_clean_close_derives_labels(tmp_path):
    path = tmp_path / "rec.h5"
    with LiveStreamWriter(path, "take", subject="s01", flush_interval=0.0) as w:
        for i in range(100):
            held = 10 <= i < 30
            w.append(i / 90, POSE, POSE, POSE, [1, 1, 1], held, label=4 if held else 0)
        w.add_segment(10, 30, 4)
    with h5py.File(path, "r") as f:  # plain h5py, no SWMR
        assert f.attrs["recording"] == "complete"
    with Dataset.open(path) as ds:
        ds.check()
        s = ds.read_stream("take")
    assert s.label[10] == 4 and s.progress[29] == 1.0 and s.progress[30] == 0.0
    assert s.n_frames == 100


WRITER = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from touche.data import LiveStreamWriter
    pose = np.array([0, 1.7, 0, 0, 0, 0, 1.0])
    w = LiveStreamWriter(sys.argv[1], "take", subject="s01", flush_interval=0.2)
    i = 0
    while True:
        held = (i % 90) >= 30 and (i % 90) < 60
        w.append(i / 90, pose, pose, pose, [1, 1, 1], held, label=2 if held else 0)
        if (i % 90) == 59:
            w.add_segment(i - 29, i + 1, 2)
        if i == 90 * 3:
            print("ready", flush=True)
        i += 1
        time.sleep(1 / 900)
    """
)


def test_kill_9_then_recover_keeps_flushed_frames(tmp_path):
    path = tmp_path / "killed.h5"
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(0.5)
        with h5py.File(path, "r", swmr=True) as f:  # a reader can follow the live file
            seen = f["streams/take/t"].shape[0]
        assert seen > 0
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        proc.stdout.close()
    with h5py.File(path, "r", swmr=True) as f:
        flushed = f["streams/take/t"].shape[0]
    assert flushed >= seen
    report = recover(path)
    assert report["status"] == "recovered"
    assert report["streams"]["take"]["frames"] == flushed
    assert (tmp_path / "killed.unrecovered.h5").exists()
    with h5py.File(path, "r") as f:  # now plain h5py reads it
        assert f["streams/take/t"].shape[0] == flushed
    with Dataset.open(path) as ds:
        ds.check()
        s = ds.read_stream("take")
    np.testing.assert_allclose(s.t, np.arange(flushed) / 90)
    assert len(s.segments) >= 3
    assert set(s.segments["label"].tolist()) == {2}
    if report["streams"]["take"]["open_segment"]:
        assert s.segments["flags"][-1] & SegmentFlag.INCOMPLETE


def test_recover_cli_on_complete_file(tmp_path):
    path = tmp_path / "ok.h5"
    with LiveStreamWriter(path, "take") as w:
        w.append(np.arange(5) / 90, np.tile(POSE, (5, 1)), np.tile(POSE, (5, 1)), np.tile(POSE, (5, 1)),
                 np.ones((5, 3)), np.zeros(5))
    r = subprocess.run([sys.executable, "-m", "studio", "recover", str(path)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "nothing to recover" in r.stdout


def test_flags_of_written_and_buffered_segments_can_change(tmp_path):
    path = tmp_path / "redo.h5"
    with LiveStreamWriter(path, "take", flush_interval=1e9) as w:
        w.append(np.arange(100) / 90, np.tile(POSE, (100, 1)), np.tile(POSE, (100, 1)), np.tile(POSE, (100, 1)),
                 np.ones((100, 3)), np.zeros(100))
        w.add_segment(10, 20, 1)
        w.flush()
        w.add_segment(30, 40, 2)  # still buffered
        assert w.n_segments == 2
        w.set_segment_flags(0, SegmentFlag.REDO)
        w.set_segment_flags(1, SegmentFlag.TOO_SHORT)
    with Dataset.open(path) as ds:
        seg = ds.read_stream("take").segments
    assert seg["flags"].tolist() == [int(SegmentFlag.REDO), int(SegmentFlag.TOO_SHORT)]
