"""A curator's checked segments (``collector.checked_segments``) and ``mocap-to-stream --segments``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from collector.checked_segments import CheckedSegmentsError, apply_checked, read_checked
from studio.cli import main
from touche.data import CLASSES, Dataset, GestureStream, SegmentFlag

CMU = Path(__file__).resolve().parents[2] / "datasets" / "cmu_swordplay_strikes.json"


def _stream(name="s1", n=200) -> GestureStream:
    pose = np.tile([0.0, 1.6, 0.0, 0.0, 0.0, 0.0, 1.0], (n, 1))
    return GestureStream.from_segments(name, np.arange(n) / 90.0, pose, pose, pose, [(10, 30, 3, 0, int(SegmentFlag.PROPOSED))])


def _write(tmp_path, streams) -> Path:
    path = tmp_path / "checked.json"
    path.write_text(json.dumps({"streams": streams}))
    return path


def test_checked_strikes_replace_the_proposals(tmp_path):
    path = _write(tmp_path, {"s1": {"frames": 200, "strikes": [[12, 40, "left"], [60, 90, "down"]], "rejected": []}})
    out = apply_checked(_stream(), read_checked(path), path)
    seg = out.segments
    assert [(int(a), int(b), CLASSES[int(k)]) for a, b, k in zip(seg["start"], seg["stop"], seg["label"])] == [(12, 40, "left"), (60, 90, "down")]
    assert np.all(seg["flags"] == 0)  # checked: no longer PROPOSED
    assert out.label[12] == CLASSES.index("left") and out.label[11] == 0 and out.progress[39] == pytest.approx(1.0)


@pytest.mark.parametrize(("streams", "problem"), [
    ({}, "non-empty \"streams\""),
    ({"s1": {"strikes": []}}, "needs \"frames\""),
    ({"s1": {"frames": 200}}, "needs a \"strikes\" list"),
    ({"s1": {"frames": 200, "strikes": [[1, 5, "sideways"]]}}, "strike 0 must be [start, stop, class]"),
    ({"s1": {"frames": 200, "strikes": [[1, 5]]}}, "strike 0 must be"),
    ({"s1": {"frames": 200, "strikes": [[10, 20, "up"], [15, 30, "up"]]}}, "strike 1 [15, 30) overlaps"),
    ({"s1": {"frames": 200, "strikes": [[190, 210, "up"]]}}, "ends past frame 200"),
])
def test_bad_files_are_refused_with_the_file_and_the_problem(tmp_path, streams, problem):
    path = _write(tmp_path, streams)
    with pytest.raises(CheckedSegmentsError) as e:
        read_checked(path)
    assert str(path) in str(e.value) and problem in str(e.value) and "\n" not in str(e.value)


def test_another_stream_or_another_length_is_refused(tmp_path):
    path = _write(tmp_path, {"s1": {"frames": 201, "strikes": []}})
    checked = read_checked(path)
    with pytest.raises(CheckedSegmentsError, match="has 200 frames here, the checked segments were made on 201"):
        apply_checked(_stream(), checked, path)
    with pytest.raises(CheckedSegmentsError, match="no checked segments for stream 's2'"):
        apply_checked(_stream("s2"), checked, path)
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(CheckedSegmentsError, match="not valid JSON"):
        read_checked(tmp_path / "bad.json")
    with pytest.raises(CheckedSegmentsError, match="no such file"):
        read_checked(tmp_path / "none.json")


def test_the_shipped_cmu_strikes_are_valid():
    checked = read_checked(CMU)
    assert sorted(checked) == ["002_07", "002_08", "002_09"]
    assert sum(len(c.strikes) for c in checked.values()) == 16


@pytest.mark.slow
def test_mocap_to_stream_applies_the_checked_cmu_strikes(shared_data, tmp_path, capsys):
    clips = [str(shared_data / "real-strikes" / "cmu-swordplay" / f"002_0{i}.bvh") for i in (7, 8, 9)]
    auto, checked = tmp_path / "auto.h5", tmp_path / "checked.h5"
    assert main(["mocap-to-stream", *clips, "--mapping", "character_creator", "--out", str(auto)]) == 0
    assert main(["mocap-to-stream", *clips, "--mapping", "character_creator", "--segments", str(CMU), "--out", str(checked)]) == 0
    assert "9 checked strikes" in capsys.readouterr().out
    data = json.loads(CMU.read_text())["streams"]
    with Dataset.open(auto, kind="gestures") as a, Dataset.open(checked, kind="gestures") as c:
        for name in ("002_07", "002_08", "002_09"):
            proposed = {(int(r["start"]), int(r["stop"]), CLASSES[int(r["label"])]) for r in a.read_stream(name).segments}
            kept = {tuple(r) for r in data[name]["strikes"]}
            rejected = {tuple(r[:3]) for r in data[name]["rejected"]}
            assert kept | rejected == proposed and not kept & rejected  # the check kept or rejected each proposal
            seg = c.read_stream(name).segments
            assert {(int(r["start"]), int(r["stop"]), CLASSES[int(r["label"])]) for r in seg} == kept
            assert np.all(seg["flags"] == 0)


def test_button_bounds_widen_the_cut_as_a_press_would(tmp_path):
    """``bounds="button"``: 0.18 of a strike's length before it, 0.33 after; never past the
    stream, never over halfway to a neighbour."""
    path = _write(tmp_path, {"s1": {"frames": 200, "strikes": [[5, 45, "left"], [60, 90, "down"], [150, 195, "up"]]}})
    out = apply_checked(_stream(), read_checked(path), path, bounds="button")
    bounds = [(int(a), int(b)) for a, b in zip(out.segments["start"], out.segments["stop"])]
    assert bounds == [(0, 52), (55, 100), (142, 200)]  # 5-7 clipped at 0; 45+13 stops halfway, 60-5 does not reach it; 195+15 clipped at 200
    assert out.segments["label"].tolist() == [CLASSES.index(c) for c in ("left", "down", "up")]
    with pytest.raises(ValueError, match="bounds must be one of checked, button"):
        apply_checked(_stream(), read_checked(path), path, bounds="wide")


def test_the_button_shares_still_hold_for_the_virtual_player():
    """The shares are measured: on the virtual player the segmenter's cut runs from ~0.12 to
    ~0.78 of the button press. A player that changes how it strikes must have them measured again."""
    from collector.checked_segments import BUTTON_LAG, BUTTON_LEAD
    from collector.sample import generate_stream
    from collector.strike_segments import find_strikes

    starts, stops = [], []
    for seed, hand in ((21, "right"), (22, "left")):
        s = generate_stream("vp", subject="vp", height_m=1.75, handedness=hand, reps=3, seed=seed)
        for f in find_strikes(s):
            mid = (int(f["start"]) + int(f["stop"])) // 2
            take = s.segments[(s.segments["start"] <= mid) & (mid < s.segments["stop"])]
            if len(take) == 1:
                a, n = int(take["start"][0]), int(take["stop"][0] - take["start"][0])
                starts.append((int(f["start"]) - a) / n)
                stops.append((int(f["stop"]) - a) / n)
    start, stop = np.median(starts), np.median(stops)
    cut = stop - start
    assert len(starts) > 30
    assert abs(BUTTON_LEAD - start / cut) < 0.1 and abs(BUTTON_LAG - (1.0 - stop) / cut) < 0.1, (start, stop)


def test_bounds_without_checked_segments_is_refused(tmp_path, capsys):
    assert main(["mocap-to-stream", str(tmp_path / "x.bvh"), "--out", str(tmp_path / "o.h5"), "--bounds", "button"]) == 2
    assert "--bounds needs --segments" in capsys.readouterr().err
    assert not (tmp_path / "o.h5").exists()
