"""The edit model: every command with undo/redo, save and reopen, audit log, atomic save."""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from labeler.edits import EditError, EditSession, read_audit
from tests.labeler.synth import gesture_stream, mocap_file, write_gestures
from touche.data import Dataset, SegmentFlag, labels_from_segments


@pytest.fixture
def gfile(tmp_path: Path) -> Path:
    path = tmp_path / "g.h5"
    write_gestures(path, [gesture_stream("a"), gesture_stream("b", subject="s02", seed=1)])
    return path


def rows(session, name="a"):
    return [tuple(int(v) for v in r) for r in session.segments(name).tolist()]


def validate(path: Path) -> None:
    with Dataset.open(path) as ds:
        ds.check()


def test_every_command_undo_redo_save_reopen(gfile: Path) -> None:
    with EditSession(gfile) as s:
        original = rows(s)
        a0, z0 = original[0][:2]
        steps = [
            lambda: s.move_boundary("a", 0, "stop", z0 + 5),
            lambda: s.move_boundary("a", 0, "start", a0 - 3),
            lambda: s.set_class("a", 1, "down_left"),
            lambda: s.split("a", 2, original[2][0] + 30),
            lambda: s.merge("a", 4),
            lambda: s.delete("a", 5),
            lambda: s.add_segment("a", 2, 20, "up"),
            lambda: s.mark_segment_bad("a", 1),
            lambda: s.edit_progress("a", original[3][0] + 10, 0.8),
            lambda: s.mark_stream_bad("b"),
            lambda: s.trim("a", 1, s.n_frames("a") - 10),
        ]
        states = [rows(s)]
        for step in steps:
            step()
            states.append(rows(s))
        assert len(set(map(tuple, states))) >= len(steps) - 2  # most steps change the table
        # undo everything, checking each intermediate state, then redo everything
        for k in range(len(steps), 0, -1):
            assert rows(s) == states[k]
            s.undo()
        assert rows(s) == original and not s.can_undo
        assert s.state("b").flags == ()
        for k in range(1, len(steps) + 1):
            s.redo()
            assert rows(s) == states[k]
        assert not s.can_redo
        final = rows(s)
        n_final = s.n_frames("a")
        assert n_final == gesture_stream("a").n_frames - 11
        label, progress = s.labels("a", 0, n_final)
        s.save()
        assert not s.dirty and not s.can_undo
        validate(gfile)
        with Dataset.open(gfile) as ds:
            st = ds.read_stream("a")
            assert [tuple(int(v) for v in r) for r in st.segments.tolist()] == final
            assert st.n_frames == n_final
            np.testing.assert_array_equal(st.label, label)
            np.testing.assert_allclose(st.progress, progress, atol=1e-6)
            assert st.attrs.get("progress_edited") is True
            assert st.t[0] == 0.0
            assert ds.info("b")["flags"] == ["bad"]
            assert st.segments["flags"][1] & SegmentFlag.BAD and not st.segments["flags"][0]
            audit = read_audit(ds)
        commands = [e["command"] for e in audit if e["action"] == "do"]
        assert commands == ["move_boundary", "move_boundary", "set_class", "split", "merge", "delete", "add_segment",
                            "mark_segment_bad", "set_progress", "mark_stream_bad", "trim"]
        assert [e["action"] for e in audit].count("undo") == len(steps)
        assert audit[-1]["action"] == "save"
        assert audit[0]["params"]["before"][0][1] == z0 and audit[0]["params"]["after"][0][1] == z0 + 5


def test_reopen_keeps_hand_edited_progress_and_appends_audit(gfile: Path) -> None:
    with EditSession(gfile) as s:
        a, z = rows(s)[2][:2]
        s.edit_progress("a", a + 5, 0.9)
        curve = s.curve("a", 2)
        assert np.all(np.diff(curve) >= 0) and curve[0] == 0 and curve[-1] == 1
        assert curve[5] == pytest.approx(0.9)
        s.save()
    with EditSession(gfile) as s:
        np.testing.assert_allclose(s.curve("a", 2), curve, atol=1e-6)
        s.derive_progress("a", 2)
        np.testing.assert_allclose(s.curve("a", 2), np.arange(z - a) / (z - a - 1), atol=1e-6)
        s.save()
    validate(gfile)
    with Dataset.open(gfile) as ds:
        assert "progress_edited" not in ds.info("a")
        _, lin = labels_from_segments(ds.n_frames("a"), ds.info("a")["segments"])
        np.testing.assert_allclose(ds.read_frames("a", "progress"), lin, atol=1e-6)
        assert [e["action"] for e in read_audit(ds)] == ["do", "save", "do", "save"]


def test_set_progress_is_kept_monotonic(gfile: Path) -> None:
    with EditSession(gfile) as s:
        a, z = rows(s)[0][:2]
        wild = np.sin(np.linspace(0, 9, z - a)) * 2
        s.set_progress("a", 0, wild)
        c = s.curve("a", 0)
        assert np.all(np.diff(c) >= 0) and c[0] == 0 and c[-1] == 1 and np.all((c >= 0) & (c <= 1))
        with pytest.raises(EditError, match="frames"):
            s.set_progress("a", 0, np.zeros(3))


def test_edits_that_break_the_table_are_refused(gfile: Path) -> None:
    with EditSession(gfile) as s:
        r = rows(s)
        with pytest.raises(EditError, match="overlap"):
            s.move_boundary("a", 0, "stop", r[1][0] + 1)
        with pytest.raises(EditError, match="empty"):
            s.move_boundary("a", 0, "stop", r[0][0])
        with pytest.raises(EditError, match="overlap"):
            s.add_segment("a", r[0][0] - 2, r[0][0] + 2, "up")
        with pytest.raises(EditError, match="cannot split"):
            s.split("a", 0, r[0][0])
        with pytest.raises(EditError, match="no next"):
            s.merge("a", len(r) - 1)
        with pytest.raises(EditError, match="no segment"):
            s.delete("a", 99)
        with pytest.raises(EditError, match="class"):
            s.set_class("a", 0, "sideways")
        with pytest.raises(EditError, match="trim"):
            s.trim("a", 10, 5)
        assert rows(s) == r and not s.can_undo and not s.dirty


def test_a_new_edit_clears_redo(gfile: Path) -> None:
    with EditSession(gfile) as s:
        s.delete("a", 0)
        s.undo()
        assert s.can_redo
        s.set_class("a", 0, 2)
        assert not s.can_redo and s.history == ["set class (a)"]


def test_listeners_hear_changes(gfile: Path) -> None:
    heard = []
    with EditSession(gfile) as s:
        s.subscribe(lambda what, name: heard.append((what, name)))
        s.delete("a", 0)
        s.undo()
        s.save()
    assert ("segments", "a") in heard and ("saved", None) in heard


def test_mocap_clip_bad_and_trim(tmp_path: Path) -> None:
    path = tmp_path / "m.h5"
    mocap_file(path)
    with EditSession(path) as s:
        with pytest.raises(EditError, match="no segments"):
            s.add_segment("clip0", 0, 5, "up")
        s.mark_stream_bad("clip1")
        s.trim("clip0", 10, 50)
        s.save()
    validate(path)
    with Dataset.open(path) as ds:
        c = ds.read_clip("clip0")
        assert c.n_frames == 40 and c.t[0] == 0.0
        assert ds.info("clip1")["flags"] == ["bad"]


_KILL_SCRIPT = """
import sys, time
from pathlib import Path
from labeler.edits import EditSession
s = EditSession(sys.argv[1])
s.delete("a", 0)
s.trim("a", 5, s.n_frames("a") - 5)
def slow(stream, frames):
    Path(sys.argv[2]).write_text("saving")
    time.sleep(60)
s.save(progress=slow)
"""


def test_kill_during_save_loses_nothing(gfile: Path, tmp_path: Path) -> None:
    before = hashlib.sha256(gfile.read_bytes()).hexdigest()
    marker = tmp_path / "marker"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2]))
    proc = subprocess.Popen([sys.executable, "-c", _KILL_SCRIPT, str(gfile), str(marker)], env=env)
    try:
        deadline = time.monotonic() + 60
        while not marker.exists():
            assert proc.poll() is None, "the saving process ended before it was killed"
            assert time.monotonic() < deadline
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    assert hashlib.sha256(gfile.read_bytes()).hexdigest() == before
    validate(gfile)
    with EditSession(gfile) as s:  # the edit model still opens it and sees the old table
        assert len(s.segments("a")) == 8
