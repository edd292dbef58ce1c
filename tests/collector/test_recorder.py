"""The recorder: headless recording through the crash-safe writer, drops, device loss, kill -9."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np

from collector.devices.base import Sample
from collector.devices.simulated import SimulatedDevice
from collector.recorder import MemorySink, Recorder, record_to_file, wait_until
from collector.session import Session, SessionConfig, Subject
from studio.cli import main as cli
from tests.collector.helpers import follows_schema, segment_directions
from touche.data import Dataset, FrameFlag, SegmentFlag

ROOT = Path(__file__).resolve().parents[2]


def test_cli_record_headless_writes_a_complete_balanced_session(tmp_path, capsys):
    out = tmp_path / "s01.h5"
    assert cli(["record", "--source", "simulated", "--reps", "2", "--subject", "s01", "--seed", "0",
                "--speed", "max", "--out", str(out), "--quiet"]) == 0
    assert "16/16 takes done" in capsys.readouterr().out
    with Dataset.open(out) as ds:
        ds.check()
        assert ds.attrs["recording"] == "complete"
        (s,) = list(ds.streams())
    follows_schema(s)
    assert s.subject == "s01" and s.source == "simulated" and s.fps == 90.0
    good = s.segments[s.segments["flags"] & (SegmentFlag.REDO | SegmentFlag.TOO_SHORT | SegmentFlag.TOO_LONG
                                               | SegmentFlag.WRONG_DIRECTION) == 0]
    assert np.bincount(good["label"], minlength=9)[1:].tolist() == [2] * 8
    taps = (s.segments["flags"] & SegmentFlag.TOO_SHORT) != 0
    assert np.all(segment_directions(s)[~taps] > 0.85)
    assert s.frame_flags is not None and not s.frame_flags.any()
    # the same command again refuses to overwrite, with one line naming the file
    assert cli(["record", "--speed", "max", "--reps", "1", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(out) in err


def test_realtime_recording_keeps_the_rate(tmp_path):
    session = Session(config=SessionConfig(reps=1, countdown_s=0.2))
    dev = SimulatedDevice(seed=1)
    path, stats = record_to_file(dev, session, tmp_path / "rt.h5", name="rt", max_seconds=1.0)
    with Dataset.open(path) as ds:
        s = ds.read_stream("rt")
    assert s.n_frames == 90
    dt = np.diff(s.t)
    assert np.all(dt > 0)
    assert abs(np.median(dt) - 1 / 90) < 1e-3
    assert stats.summary()["frames"] == 90 and len(stats.deviations) + stats.dropped == 90


def test_missed_ticks_are_written_as_dropped_copies(monkeypatch):
    """The sampler wakes 3.6 periods late at tick 10: ticks 10-12 are DROPPED copies, 13 is LATE."""
    import collector.recorder as recorder_mod

    now = {"t": 0.0}

    def fake_wait(target, clock, spin_s):
        now["t"] = max(now["t"], target) + (3.6 / 90 if abs(target - 10 / 90) < 1e-9 else 0.0)
        return now["t"]

    monkeypatch.setattr(recorder_mod, "wait_until", fake_wait)
    session = Session(config=SessionConfig(reps=1, countdown_s=0.1))
    sink = MemorySink()
    rec = Recorder(SimulatedDevice(seed=0), session, sink, clock=lambda: now["t"], spin_s=0.0)
    rec.run(max_seconds=0.5)
    s = sink.to_stream("x")
    assert s.n_frames == 45
    flags = s.frame_flags
    assert flags[:10].tolist() == [0] * 10
    assert (flags[10:13] == FrameFlag.DROPPED).all() and flags[13] == FrameFlag.LATE
    assert not flags[14:].any()
    assert rec.stats.dropped == 3 and rec.stats.late == 1
    assert np.all(np.diff(s.t) > 0)
    np.testing.assert_array_equal(s.right[10:13], np.repeat(s.right[9:10], 3, axis=0))
    assert s.tracked[10:13].all()  # a repeat of the last frame, tracked as it was


def test_wait_until_reaches_the_target():
    t = time.monotonic() + 0.01
    assert wait_until(t) >= t


def test_device_lost_mid_take_leaves_a_flagged_take_and_recording_goes_on(tmp_path):
    # find when the first take is held, then disconnect the device in the middle of it
    probe = Session(config=SessionConfig(reps=1, seed=2))
    sink = MemorySink()
    Recorder(SimulatedDevice(seed=2), probe, sink, realtime=False).run()
    first = probe.takes[0]
    t_lost = (first.start + first.stop) / 2 / 90
    session = Session(config=SessionConfig(reps=1, seed=2))
    path, stats = record_to_file(SimulatedDevice(seed=2, disconnect_at=t_lost, lost_for_s=1.5), session,
                                 tmp_path / "lost.h5", name="lost", realtime=False)
    with Dataset.open(path) as ds:
        ds.check()
        s = ds.read_stream("lost")
    assert s.segments[0]["flags"] & SegmentFlag.DEVICE_LOST
    assert s.segments[0]["stop"] == int(np.ceil(t_lost * 90))
    lost = (s.frame_flags & FrameFlag.DEVICE_LOST) != 0
    assert 1.4 * 90 <= lost.sum() <= 2.6 * 90  # lost for 1.5 s, reopened within the next second
    assert not s.tracked[lost].any()
    assert stats.reconnects == 1
    assert session.done and session.good_takes == 8  # the lost class was asked again


class _Flaky:
    """A device whose reads return nothing now and then (a network source with gaps)."""

    name = "flaky"

    def __init__(self):
        self.n = 0

    def open(self):
        pass

    def close(self):
        pass

    def read(self, t):
        self.n += 1
        if self.n % 5 == 0:
            return None
        return Sample(t=t, poses=np.tile([0, 1.6, 0, 0, 0, 0, 1.0], (3, 1)), tracked=[True, self.n % 7 != 0, True])


def test_no_new_sample_repeats_the_pose_and_flags_dropped():
    session = Session(config=SessionConfig(reps=1))
    sink = MemorySink()
    Recorder(_Flaky(), session, sink, realtime=False).run(max_seconds=1.0)
    s = sink.to_stream("f")
    assert np.count_nonzero(s.frame_flags == FrameFlag.DROPPED) == 18
    assert s.tracked[4].all() and s.tracked[6].tolist() == [True, False, True]  # 4 dropped: as frame 3


def _record_then_kill(out: Path, *, group: bool, seconds: float = 3.5) -> float:
    """``touche record`` in real time, killed with SIGKILL after ``seconds`` of recording (the
    whole process group, writer included, or the recorder alone); returns the recording time
    at the kill. Waits until every process of the group has gone."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(
        [sys.executable, "-m", "studio", "record", "--source", "simulated", "--speed", "realtime", "--reps", "20",
         "--countdown", "0.5", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT, start_new_session=True,
    )
    try:
        line = proc.stdout.readline()
        assert line.startswith("recording to"), line + proc.stderr.read()
        started = time.monotonic()  # the line is printed at frame 0
        time.sleep(seconds)
        if group:
            os.killpg(proc.pid, signal.SIGKILL)
        else:
            proc.send_signal(signal.SIGKILL)
        killed_after = time.monotonic() - started
        proc.wait(timeout=10)
        end = time.monotonic() + 30
        while time.monotonic() < end:  # the orphaned writer finishes its last flush, then exits
            try:
                os.killpg(proc.pid, 0)
            except ProcessLookupError:
                break
            time.sleep(0.05)
        else:
            os.killpg(proc.pid, signal.SIGKILL)
            raise AssertionError("the writer kept running after the recorder was killed")
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stdout.close()
        proc.stderr.close()
    return killed_after


def _recovered(out: Path):
    with h5py.File(out, "r", swmr=True) as f:
        assert f.attrs["recording"] == "in progress"
    assert cli(["recover", str(out)]) == 0
    with Dataset.open(out) as ds:
        ds.check()
        (s,) = list(ds.streams())
    follows_schema(s)
    assert (out.parent / (out.stem + ".unrecovered.h5")).exists()
    return s


def test_kill_9_of_recorder_and_writer_keeps_everything_but_the_last_second(tmp_path):
    out = tmp_path / "killed.h5"
    killed_after = _record_then_kill(out, group=True)
    s = _recovered(out)
    kept = s.n_frames / 90.0
    assert kept >= killed_after - 1.0 - 0.1, (kept, killed_after)  # 0.1 s: the kill's own delivery
    assert kept <= killed_after + 0.1
    assert len(s.segments) >= 1


def test_kill_9_of_the_recorder_alone_loses_nothing_it_handed_to_the_writer(tmp_path):
    out = tmp_path / "orphan.h5"
    killed_after = _record_then_kill(out, group=False)
    s = _recovered(out)
    kept = s.n_frames / 90.0
    assert kept >= killed_after - 0.15, (kept, killed_after)  # the writer read the ring to its end
    assert kept <= killed_after + 0.1


def test_subject_metadata_reaches_the_file(tmp_path):
    session = Session(config=SessionConfig(reps=1, blade_m=1.2), subject=Subject("s07", 1.64, "left", "tall boots"))
    path, _ = record_to_file(SimulatedDevice(seed=0, handedness="left", height_m=1.64, blade_m=1.2), session,
                             tmp_path / "m.h5", name="m", realtime=False, max_seconds=5)
    with Dataset.open(path) as ds:
        s = ds.read_stream("m")
    assert (s.subject, s.height_m, s.handedness) == ("s07", 1.64, "left")
    assert s.attrs["notes"] == "tall boots" and s.attrs["blade_m"] == 1.2
