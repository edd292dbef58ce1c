"""The fight file kind: atomic writes, round trip, and hostile files refused in one line."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from play.video import render_video, video_frames
from touche import ToucheError
from touche.data import DatasetError
from touche.data.fight import LAYOUT, FightRecording, read_fight, write_fight
from touche.runtime.placement import CharacterFrame
from touche.skeleton import default_skeleton

SK = default_skeleton()


def recording(n: int = 180, seed: int = 0) -> FightRecording:
    """A plausible fight: a player standing with its blade forward, the character 1.7 m away."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 90.0
    q = np.array([0.0, 0.0, 0.0, 1.0])
    head = np.tile(np.r_[[0.0, 1.63, 0.0], q], (n, 1))
    head[:, 0] = 0.02 * np.sin(t)
    right = np.tile(np.r_[[0.05, 1.1, -0.35], q], (n, 1))
    right[:, 0] += 0.3 * np.sin(3 * t)
    left = np.tile(np.r_[[0.0, 1.0, -0.3], q], (n, 1))
    rest = SK.rest_positions()
    joints = np.repeat(rest[None], n, axis=0) + rng.normal(0, 0.002, (n, SK.n_joints, 3))
    sword = np.repeat(np.array([[[0.1, 1.8, 0.9], [0.0, 1.05, 0.33]]]), n, axis=0)
    arrays = {
        "player/t": t, "player/head": head, "player/left": left, "player/right": right,
        "player/tracked": np.ones((n, 3), bool), "player/button": np.zeros(n, bool),
        "character/joint_pos": joints, "character/joint_rot": np.tile(q, (n, SK.n_joints, 1)),
        "character/sword": sword, "character/placement": np.tile(CharacterFrame([0, 0, -1.7]).as_pose(), (n, 1)),
        "character/state": np.minimum(np.arange(n) // 60, 2).astype(np.int8),
        "recognition/label": (np.arange(n) // 20 % 9).astype(np.int8), "recognition/progress": (np.arange(n) % 20) / 19.0,
    }
    events = [{"type": "start", "t": 0.0, "frame": 0},
              {"type": "block", "t": 0.5, "frame": 45, "attacker": "player", "point": [0.0, 1.3, -0.8], "relative_speed": 3.0},
              {"type": "hit", "t": 1.0, "frame": 90, "attacker": "character", "target": "head", "point": [0.0, 1.6, 0.0],
               "relative_speed": 5.0},
              {"type": "end", "t": n / 90, "frame": n, "frames": n}]
    return FightRecording(SK, arrays, events, seed=3, preset={"name": "D"}, params={"attack_rate": 0.3},
                          config={"blade_m": 1.0}, models={"gesture": {"path": "x"}}, source={"player": "simulated"})


def test_round_trip_and_an_atomic_write(tmp_path):
    rec = recording()
    path = write_fight(tmp_path / "f.h5", rec)
    assert not list(tmp_path.glob(".f.h5.tmp-*"))
    back = read_fight(path)
    assert back.n_frames == 180 and back.events == rec.events and back.seed == 3
    assert back.preset == {"name": "D"} and back.models == rec.models and back.skeleton == SK
    for name in LAYOUT:
        np.testing.assert_allclose(back[name].astype(np.float64), np.asarray(rec[name], np.float64), atol=1e-6)


def test_a_ten_second_video_without_a_display(tmp_path):
    import cv2

    rec = recording(900)
    for view in ("player", "side"):
        out = render_video(rec, tmp_path / f"{view}.mp4", view=view, size=(320, 240))
        cap = cv2.VideoCapture(str(tmp_path / f"{view}.mp4"))
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        ok, frame = cap.read()
        cap.release()
        assert out["frames"] == n == video_frames(rec, 30.0) == 300
        assert ok and frame.shape == (240, 320, 3) and frame.std() > 5  # something was drawn
    with pytest.raises(ToucheError, match="must divide"):
        render_video(rec, tmp_path / "x.mp4", fps=25)


def _corrupt(tmp_path, edit) -> str:
    path = write_fight(tmp_path / "f.h5", recording())
    with h5py.File(path, "r+") as h5:
        edit(h5)
    with pytest.raises(DatasetError) as e:
        read_fight(path)
    msg = str(e.value)
    assert "\n" not in msg and str(path) in msg
    return msg


def test_hostile_files_are_refused_in_one_line(tmp_path):
    assert "expected a fight file" in _corrupt(tmp_path, lambda h5: h5.attrs.__setitem__("kind", "gestures"))
    assert "schema version 9" in _corrupt(tmp_path, lambda h5: h5.attrs.__setitem__("schema", 9))

    def reshape(h5):
        del h5["character/sword"]
        h5["character/sword"] = np.zeros((180, 3, 3), np.float32)

    assert "/character/sword has shape (180, 3, 3)" in _corrupt(tmp_path, reshape)

    def shorter(h5):
        del h5["player/head"]
        h5["player/head"] = np.zeros((10, 7), np.float32)

    assert "has 10 frames" in _corrupt(tmp_path, shorter)

    def nan(h5):
        h5["character/joint_pos"][5, 3, 1] = np.nan

    assert "NaN" in _corrupt(tmp_path, nan)
    assert "not JSON" in _corrupt(tmp_path, lambda h5: h5.attrs.__setitem__("params", "{oops"))

    def bad_event(h5):
        del h5["events"]
        h5.create_dataset("events", data=np.array(['{"t": 1}'], dtype=object), dtype=h5py.string_dtype())

    assert "not an event object" in _corrupt(tmp_path, bad_event)

    def forged(h5):  # a header claiming ten million frames whose data is not there
        for name in LAYOUT:
            tail, dtype = h5[name].shape[1:], h5[name].dtype
            del h5[name]
            h5.create_dataset(name, shape=(10_000_000, *tail), dtype=dtype, chunks=(4096, *tail), compression="gzip")

    assert "chunks: truncated or forged" in _corrupt(tmp_path, forged)
    truncated = tmp_path / "cut.h5"
    data = (tmp_path / "f.h5").read_bytes()
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(DatasetError, match=r"truncated|damaged"):
        read_fight(truncated)
    with pytest.raises(DatasetError, match="no such file"):
        read_fight(tmp_path / "none.h5")
