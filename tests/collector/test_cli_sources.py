"""`touche record` with other sources, `touche devices`, and one-line errors."""

from __future__ import annotations

import json

from studio.cli import main as cli
from touche.data import Dataset


def test_record_from_a_replayed_file_at_full_speed(tmp_path, capsys):
    src = tmp_path / "src.h5"
    assert cli(["record", "--reps", "1", "--seed", "3", "--speed", "max", "--out", str(src), "--quiet"]) == 0
    again = tmp_path / "again.h5"
    assert cli(["record", "--source", "replay", "--replay-file", str(src), "--reps", "2", "--speed", "max",
                "--out", str(again), "--quiet"]) == 0
    with Dataset.open(src) as a, Dataset.open(again) as b:
        a.check()
        b.check()
        s, r = next(a.streams()), next(b.streams())
    assert r.source == "replay"
    assert s.n_frames <= r.n_frames <= s.n_frames + 9  # stops when the replay ends
    # the prompts follow the replayed segments (not a protocol of --reps 2): every recorded take
    # comes back at its frames, struck and prompted as it was recorded
    for key in ("start", "stop", "label", "prompted"):
        assert r.segments[key].tolist() == s.segments[key].tolist(), key
    assert "flags" not in capsys.readouterr().out


def test_record_errors_are_one_line(tmp_path, capsys):
    cases = [
        (["record", "--source", "replay", "--out", str(tmp_path / "a.h5")], "needs --replay-file"),
        (["record", "--source", "replay", "--replay-file", str(tmp_path / "none.h5"), "--out", str(tmp_path / "b.h5")],
         "none.h5"),
        (["record", "--source", "kinect", "--out", str(tmp_path / "c.h5")], "unknown device backend"),
        (["record", "--speed", "fast", "--out", str(tmp_path / "d.h5")], "--speed"),
        (["record", "--height", "3.1", "--out", str(tmp_path / "e.h5")], "height"),
        (["record", "--source", "hid", "--out", str(tmp_path / "f.h5")], "--hid-button"),
        (["record", "--source", "udp", "--speed", "max", "--out", str(tmp_path / "g.h5")], "faster than live"),
    ]
    for argv, needle in cases:
        assert cli(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and needle in err, (argv, err)
        assert not (tmp_path / argv[-1]).exists()


def test_devices_lists_backends_with_reasons(capsys):
    assert cli(["devices", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    names = [b["name"] for b in info["backends"]]
    assert names[:3] == ["simulated", "replay", "udp"]
    assert all(b["available"] or b["reason"] for b in info["backends"])
    assert cli(["devices"]) == 0
    assert "simulated" in capsys.readouterr().out
