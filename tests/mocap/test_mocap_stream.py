"""``touche mocap-to-stream``: mocap as head + controller streams, with proposed strikes.

A synthetic swordplay clip made here, with known strikes (every class, each with a wind-up
and a recovery), goes the whole way: a BVH with a sword joint -> mapping -> 90 Hz stream ->
segments, whose bounds and directions must match the truth. The real clips of
``../shared/data`` convert too (skipped when absent).
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from collector.mocap.bvh import write_bvh
from collector.mocap.mapping import load_mapping
from collector.mocap.to_stream import StreamRig, clip_to_stream, convert_file, read_clips
from studio.cli import main
from touche.data import Dataset, SegmentFlag
from touche.data.schema import CLASS_DIRECTIONS, CLASSES
from touche.skeleton import JOINTS, PARENTS, default_skeleton

FPS = 60.0
J = {n: i for i, n in enumerate(JOINTS)}
REST = default_skeleton().rest_positions()
GUARD = np.array([0.0, 0.8, 1.0]) / np.linalg.norm([0.0, 0.8, 1.0])  # up and forward (+Z)
# phases of one strike (s): wind-up, turn, strike, hold, recovery, rest
PHASES = (0.45, 0.08, 0.3, 0.15, 0.7, 0.6)


def _ease(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)


def _turn(a: np.ndarray, b: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Directions from a to b (slerp) at progress s (N,)."""
    r = Rotation.from_matrix(np.stack([np.eye(3), Rotation.align_vectors([b], [a])[0].as_matrix()]))
    return Slerp([0.0, 1.0], r)(s).apply(a)


def blade_track(classes: list[int]) -> tuple[np.ndarray, list[tuple[float, float, int]]]:
    """(T, 3) blade direction at FPS in the performer's frame (faces +Z, right is -X) and the
    true strikes (start s, stop s, class)."""
    t = np.arange(0.0, 0.8 + len(classes) * sum(PHASES), 1.0 / FPS)
    D = np.tile(GUARD, (len(t), 1))
    truth = []
    t0 = 0.8
    for k in classes:
        dx, dy = CLASS_DIRECTIONS[k]
        d = np.array([-dx, dy, 0.0])  # the performer's right is -X
        start = (0.55 * np.array([0.0, 0.0, 1.0]) - 0.9 * d) / np.linalg.norm(0.55 * np.array([0, 0, 1.0]) - 0.9 * d)
        end = (0.55 * np.array([0.0, 0.0, 1.0]) + 0.9 * d) / np.linalg.norm(0.55 * np.array([0, 0, 1.0]) + 0.9 * d)
        wind, turn, strike, hold, recover, rest = PHASES
        edges = np.cumsum([t0, wind, turn, strike, hold, recover])
        for (a, b), src, dst in (((edges[0], edges[1]), GUARD, start), ((edges[2], edges[3]), start, end),
                                 ((edges[4], edges[5]), end, GUARD)):
            m = (t >= a) & (t < b)
            D[m] = _turn(src, dst, _ease((t[m] - a) / (b - a)))
        D[(t >= edges[1]) & (t < edges[2])] = start
        D[(t >= edges[3]) & (t < edges[4])] = end
        truth.append((edges[2], edges[3], k))
        t0 = edges[5] + rest
    return D, truth


def swordplay_bvh(path, classes: list[int]) -> list[tuple[float, float, int]]:
    """A BVH of our skeleton plus a sword (joints ``sword_hilt``, ``sword_tip`` under the right
    hand), every joint driven by position channels, in centimetres; returns the truth."""
    D, truth = blade_track(classes)
    T = len(D)
    pos = np.tile(np.concatenate([REST, np.zeros((2, 3))]), (T, 1, 1))
    hilt_centre = REST[J["spine2"]] + [0.0, 0.05, 0.35] + 0.1 * (D - GUARD)
    upper, lower = hilt_centre + 0.06 * D, hilt_centre - 0.06 * D
    pos[:, J["right_hand"]] = upper + [0.08, 0.0, 0.0]  # wrist: the grip is 8 cm along the hand (-X)
    pos[:, J["left_hand"]] = lower - [0.08, 0.0, 0.0]
    pos[:, -2], pos[:, -1] = upper, upper + 1.0 * D
    parents = list(PARENTS) + [J["right_hand"], len(JOINTS)]
    local = {j: (pos[:, j] - pos[:, p]) * 100.0 for j, p in enumerate(parents) if p >= 0}
    offsets = np.concatenate([default_skeleton().offsets, np.zeros((2, 3))]) * 100.0
    write_bvh(path, list(JOINTS) + ["sword_hilt", "sword_tip"], parents, offsets,
              np.tile([0.0, 0.0, 0.0, 1.0], (T, len(parents), 1)), pos[:, 0] * 100.0, 1.0 / FPS, positions=local)
    return truth


def sword_joint_mapping(tmp_path):
    doc = json.loads(Path(load_mapping("touche_skeleton").path).read_text())
    doc["sword"] = {"tip": ["sword_tip"], "hilt": ["sword_hilt"]}
    path = tmp_path / "with_sword.json"
    path.write_text(json.dumps(doc))
    return path


def _iou(a: tuple[int, int], b: tuple[int, int]) -> float:
    inter = max(0, min(a[1], b[1]) - max(a[0], b[0]))
    return inter / (max(a[1], b[1]) - min(a[0], b[0]))


ALL = [1, 2, 3, 4, 5, 6, 7, 8, 5, 3]


def test_known_strikes_are_found_with_their_directions(tmp_path):
    bvh = tmp_path / "swordplay.bvh"
    truth = swordplay_bvh(bvh, ALL)
    conv = convert_file(bvh, load_mapping(sword_joint_mapping(tmp_path)))
    assert not conv.error, conv.error
    (stream,) = conv.streams
    assert stream.fps == 90.0 and stream.problems() == [] and stream.handedness == "right"
    seg = stream.segments
    assert len(seg) == len(truth), [(int(s["start"]), CLASSES[s["label"]]) for s in seg]
    for s, (a, b, k) in zip(seg, truth):
        assert CLASSES[int(s["label"])] == CLASSES[k]
        assert _iou((int(s["start"]), int(s["stop"])), (round(a * 90), round(b * 90))) > 0.5, (s, a, b)
        assert int(s["flags"]) == int(SegmentFlag.PROPOSED)
    # the stream's blade is the mocap's sword: the tip 1 m out along the right controller's -Z
    assert stream.attrs["blade_m"] == pytest.approx(1.0, abs=1e-3)


def test_the_rig_places_eyes_and_controllers(tmp_path):
    bvh = tmp_path / "swordplay.bvh"
    swordplay_bvh(bvh, [3])
    (clip,), height = read_clips(bvh, load_mapping(sword_joint_mapping(tmp_path)))
    s = clip_to_stream(clip, StreamRig(eye_offset=(0.0, 0.08, 0.10)), height_m=height)
    head = REST[J["head"]]
    # facing -Z now: the eyes 10 cm in front of the head joint (towards -Z), 8 cm above it
    np.testing.assert_allclose(s.head[0, :3], [-head[0], head[1] + 0.08, -head[2] - 0.10], atol=1e-4)
    fwd = Rotation.from_quat(s.head[0, 3:]).apply([0.0, 0.0, -1.0])
    np.testing.assert_allclose(fwd, [0.0, 0.0, -1.0], atol=1e-5)
    # both controllers on the hilt at the guard, the blade ahead of the player (-Z) and up
    minus_z = Rotation.from_quat(s.right[0, 3:]).apply([0.0, 0.0, -1.0])
    np.testing.assert_allclose(minus_z, GUARD * [1, 1, -1], atol=1e-4)
    np.testing.assert_allclose(s.right[0, :3] - s.left[0, :3], 0.12 * minus_z, atol=1e-4)  # the upper hand
    np.testing.assert_allclose(Rotation.from_quat(s.left[0, 3:]).apply([0.0, 0.0, -1.0]), minus_z, atol=1e-4)


def test_cli_writes_proposed_segments_and_never_its_inputs(tmp_path, capsys):
    bvh = tmp_path / "swordplay.bvh"
    swordplay_bvh(bvh, [5, 7])
    mapping = sword_joint_mapping(tmp_path)
    out = tmp_path / "gestures.h5"
    assert main(["mocap-to-stream", str(bvh), "--mapping", str(mapping), "--out", str(out)]) == 0
    assert "2 proposed strikes (down 1, left 1)" in capsys.readouterr().out
    with Dataset.open(out, kind="gestures") as ds:
        s = ds.read_stream("swordplay")
        assert s.problems() == [] and list(s.segments["label"]) == [5, 7]
        assert np.all(s.segments["flags"] & SegmentFlag.PROPOSED)
    assert main(["mocap-to-stream", str(bvh), "--mapping", str(mapping), "--out", str(out), "--segment", "none", "--overwrite"]) == 0
    with Dataset.open(out) as ds:
        assert len(ds.read_stream("swordplay").segments) == 0
    before = bvh.read_bytes()
    assert main(["mocap-to-stream", str(bvh), "--mapping", str(mapping), "--out", str(bvh), "--overwrite"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is one of the inputs" in err[0]
    assert bvh.read_bytes() == before


def test_bad_inputs_give_one_line(tmp_path, capsys):
    bad = tmp_path / "broken.bvh"
    bad.write_text("HIERARCHY\nROOT hips\n{\n")
    assert main(["mocap-to-stream", str(bad), "--mapping", "touche_skeleton", "--out", str(tmp_path / "o.h5")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and str(bad) in err[0] and err[1].endswith("nothing written")
    assert not (tmp_path / "o.h5").exists()
    bvh = tmp_path / "swordplay.bvh"
    swordplay_bvh(bvh, [1])
    assert main(["mocap-to-stream", str(bvh), "--out", str(tmp_path / "o.h5")]) == 2  # no mapping
    assert "needs --mapping" in capsys.readouterr().err


def test_mapped_mocap_datasets_convert(tmp_path):
    """A mocap.h5 (the import's output, 30 fps) converts clip by clip."""
    bvh = tmp_path / "swordplay.bvh"
    swordplay_bvh(bvh, [2, 6])
    mocap = tmp_path / "mocap.h5"
    assert main(["import-mocap", str(bvh), "--mapping", str(sword_joint_mapping(tmp_path)), "--out", str(mocap), "--kind", "attack", "--quiet"]) == 0
    conv = convert_file(mocap, None)
    assert not conv.error
    (s,) = conv.streams
    assert s.fps == 90.0 and [CLASSES[k] for k in s.segments["label"]] == ["up_right", "down_left"]
    with h5py.File(mocap) as f:  # the input is untouched
        assert f.attrs["kind"] == "mocap"


@pytest.mark.parametrize("name", ["002_07.bvh", "002_08.bvh", "002_09.bvh", "002_05.bvh"])
def test_real_cmu_clips_convert(shared_data, name):
    conv = convert_file(shared_data / "real-strikes" / "cmu-swordplay" / name, load_mapping("character_creator"))
    assert not conv.error, conv.error
    (s,) = conv.streams
    assert s.problems() == [] and s.fps == 90.0 and s.duration > 8.0
    assert 1.55 < np.median(s.head[:, 1]) < 1.8  # eye height of a 1.8 m person
    reach = np.linalg.norm(s.right[:, :3] - s.head[:, :3], axis=1)
    assert np.percentile(reach, 99) < 1.0  # the hands stay within arm's reach of the eyes
    if name != "002_05.bvh":  # swordplay: strikes proposed, every one flagged
        assert len(s.segments) >= 3 and np.all(s.segments["flags"] & SegmentFlag.PROPOSED)


def test_real_bandai_slash_converts(shared_data):
    conv = convert_file(shared_data / "bvh" / "dataset-1_slash_normal_001.bvh", load_mapping("bandai_namco"))
    assert not conv.error
    (s,) = conv.streams
    assert [CLASSES[k] for k in s.segments["label"]] == ["down", "down", "down"]  # three slashes, by eye


def test_an_input_by_another_name_is_refused_before_anything_is_converted(tmp_path, capsys):
    bvh = tmp_path / "swordplay.bvh"
    swordplay_bvh(bvh, [5])
    mapping = sword_joint_mapping(tmp_path)
    before = bvh.read_bytes()
    (tmp_path / "link.h5").hardlink_to(bvh)  # the same file under another name
    for out in (tmp_path / "link.h5", mapping):
        assert main(["mocap-to-stream", str(bvh), "--mapping", str(mapping), "--out", str(out), "--overwrite"]) == 2
        captured = capsys.readouterr()
        assert "is one of the inputs" in captured.err and captured.out == ""  # refused before converting
    assert bvh.read_bytes() == before
