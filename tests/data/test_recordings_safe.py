"""Recordings stay safe: ``recover`` refuses a live recording, which goes on;
a second recovery never replaces the first backup; bad names fail before anything is recorded."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from touche.data import Dataset, DatasetError, LiveStreamWriter, recover
from touche.data.names import BadNameError
from touche.data.recording_lock import holder, lock_path

ROOT = Path(__file__).resolve().parents[2]
POSE = np.array([0, 1.7, 0, 0, 0, 0, 1.0])

WRITER = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from touche.data import LiveStreamWriter
    pose = np.array([0, 1.7, 0, 0, 0, 0, 1.0])
    w = LiveStreamWriter(sys.argv[1], "take", subject="s01", flush_interval=0.05)
    i = 0
    print("recording", flush=True)
    while sys.stdin.readline().strip() != "stop":  # one block of 90 frames per line read
        for _ in range(90):
            w.append(i / 90, pose, pose, pose, [1, 1, 1], False)
            i += 1
        w.flush()
        print(i, flush=True)
    w.close()
    print("closed", i, flush=True)
    """
)


def _writer(path: Path) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(path)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            text=True, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.stdout.readline().strip() == "recording"
    return proc


def _block(proc: subprocess.Popen) -> int:
    proc.stdin.write("more\n")
    proc.stdin.flush()
    return int(proc.stdout.readline())


def test_recover_refuses_a_live_recording_and_the_recording_goes_on(tmp_path):
    path = tmp_path / "live.h5"
    proc = _writer(path)
    try:
        _block(proc)
        assert holder(path) == proc.pid
        with pytest.raises(DatasetError, match=f"being recorded right now \\(writer process {proc.pid}\\)"):
            recover(path)
        r = subprocess.run([sys.executable, "-m", "studio", "recover", str(path)], capture_output=True, text=True,
                           cwd=ROOT, timeout=120)
        assert r.returncode == 2 and "being recorded" in r.stderr and len(r.stderr.strip().splitlines()) == 1
        with pytest.raises(DatasetError, match="being recorded right now"):
            Dataset.open(path)
        assert not (tmp_path / "live.unrecovered.h5").exists()
        for _ in range(3):
            frames = _block(proc)  # the writer goes on after the refusals
        proc.stdin.write("stop\n")
        proc.stdin.flush()
        assert proc.stdout.readline().split() == ["closed", str(frames)]
        assert proc.wait(timeout=30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdin.close()
        proc.stdout.close()
    with Dataset.open(path) as ds:
        ds.check()
        assert ds.n_frames("take") == frames and ds.attrs["recording"] == "complete"
    assert holder(path) is None and not lock_path(path).exists()


def _killed_recording(path: Path) -> int:
    proc = _writer(path)
    frames = _block(proc)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    proc.stdin.close()
    proc.stdout.close()
    return frames


def test_a_second_recovery_never_replaces_the_first_backup(tmp_path):
    path = tmp_path / "take.h5"
    first = _killed_recording(path)
    assert holder(path) is None  # the kernel dropped the killed writer's lock
    report = recover(path)
    assert report["status"] == "recovered" and report["backup"] == str(tmp_path / "take.unrecovered.h5")
    backup_bytes = (tmp_path / "take.unrecovered.h5").read_bytes()
    path.unlink()
    second = _killed_recording(path)  # a new recording under the same name, killed as well
    report = recover(path)
    assert report["backup"] == str(tmp_path / "take.unrecovered-2.h5")
    assert (tmp_path / "take.unrecovered.h5").read_bytes() == backup_bytes
    with h5py.File(tmp_path / "take.unrecovered.h5", "r", swmr=True) as f:
        assert f["streams/take/t"].shape[0] == first
    with Dataset.open(path) as ds:
        assert ds.n_frames("take") == second


@pytest.mark.parametrize("name", ["a/b", "../../x", ".", "a\nb", "a\u202eb"])
def test_bad_stream_names_fail_before_the_file_exists(tmp_path, name):
    with pytest.raises(BadNameError, match="stream name"):
        LiveStreamWriter(tmp_path / "r.h5", name)
    assert not (tmp_path / "r.h5").exists() and not lock_path(tmp_path / "r.h5").exists()


@pytest.mark.parametrize("option, value", [("--name", "a/b"), ("--name", "../../x"), ("--name", "."), ("--subject", "s/01")])
def test_record_refuses_a_bad_name_before_the_session(tmp_path, option, value):
    out = tmp_path / "s.h5"
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "studio", "record", "--speed", "max", "--reps", "1", "--out", str(out),
                        option, value, "--quiet"], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 2 and option in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not out.exists() and time.monotonic() - t0 < 60


def test_the_writer_never_writes_through_a_planted_link(tmp_path):
    victim = tmp_path / "victim.h5"
    victim.write_bytes(b"precious")
    link = tmp_path / "rec.h5"
    link.symlink_to(victim)
    with pytest.raises(DatasetError, match="already exists"):
        LiveStreamWriter(link, "take")
    with LiveStreamWriter(link, "take", overwrite=True) as w:  # replaces the link, not its target
        w.append(0.0, POSE, POSE, POSE, [1, 1, 1], False)
    assert victim.read_bytes() == b"precious" and not link.is_symlink()


def test_a_left_over_whose_last_block_was_never_written_still_recovers(tmp_path):
    path = tmp_path / "cut.h5"
    with LiveStreamWriter(path, "take", flush_interval=0.0) as w:
        for i in range(100):
            w.append(i / 90, POSE, POSE, POSE, [1, 1, 1], False)
    with h5py.File(path, "r+") as f:  # as a kill between a resize and its write leaves it
        f.attrs["recording"] = "in progress"
        for key in ("t", "head", "left", "right", "tracked", "button", "label", "progress", "frame_flags"):
            f[f"streams/take/{key}"].resize(20_000, axis=0)
        f["streams/take/t"][100:] = np.arange(100, 20_000) / 90
    report = recover(path)
    assert report["streams"]["take"]["frames"] == 20_000
    with Dataset.open(path) as ds:
        ds.check()  # the unwritten poses were repaired from the last written one
