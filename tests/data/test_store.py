import json

import h5py
import numpy as np
import pytest

from tests.data.helpers import make_clip, make_stream
from touche.data import CLASSES, Dataset, DatasetError, GestureStream, SegmentFlag, labels_from_segments, make_segments
from touche.skeleton import N_JOINTS, default_skeleton


def test_labels_follow_schema_v1():
    seg = make_segments([(2, 6, 4), (8, 9, 1)])
    label, progress = labels_from_segments(12, seg)
    assert label.tolist() == [0, 0, 4, 4, 4, 4, 0, 0, 1, 0, 0, 0]
    np.testing.assert_allclose(progress[2:6], [0, 1 / 3, 2 / 3, 1])
    assert progress[8] == 1.0
    assert np.all(progress[[0, 1, 6, 7, 9, 10, 11]] == 0)


def test_stream_roundtrip_keeps_everything(tmp_path):
    s = make_stream(attrs={"notes": "left-footed", "flags": ["checked"]})
    path = tmp_path / "g.h5"
    with Dataset.create(path, "gestures") as ds:
        ds.write_stream(s)
        ds.write_stream(s.replace(name="s0_aug1", augmented_from="s0", augment={"height_m": 0.03}))
    with Dataset.open(path) as ds:
        ds.check()
        assert ds.names() == ["s0", "s0_aug1"]
        r = ds.read_stream("s0")
        a = ds.read_stream("s0_aug1")
    for key in ("t", "head", "left", "right", "tracked", "button", "label", "progress"):
        np.testing.assert_array_equal(getattr(r, key), getattr(s, key))
    np.testing.assert_array_equal(r.segments, s.segments)
    assert r.subject == "s01" and r.attrs["notes"] == "left-footed" and r.attrs["flags"] == ["checked"]
    assert a.augmented_from == "s0" and a.augment == {"height_m": 0.03}
    assert r.augmented_from is None


def test_stream_is_copied_not_aliased():
    s = make_stream()
    head = s.head
    s2 = s.replace(name="x")
    assert s2.head is not head
    with pytest.raises(ValueError, match="shape"):
        s.replace(head=np.zeros((3, 7)))


def test_splits_keep_copies_with_their_original(tmp_path):
    path = tmp_path / "g.h5"
    with Dataset.create(path, "gestures") as ds:
        for i in range(10):
            s = make_stream(f"s{i}", n=200, segments=[(20, 60, 1 + i % 8)])
            ds.write_stream(s)
            for k in range(2):
                ds.write_stream(s.replace(name=f"s{i}_aug{k}", augmented_from=f"s{i}", augment={"k": k}))
        splits = ds.make_splits(seed=3)
    assert set(splits) == {"train", "val", "test"}
    assert len(splits["train"]) == 7 * 3
    owner = {n: split for split, names in splits.items() for n in names}
    for i in range(10):
        assert owner[f"s{i}"] == owner[f"s{i}_aug0"] == owner[f"s{i}_aug1"]
    with Dataset.open(path) as ds:
        assert ds.splits() == splits


def test_mocap_roundtrip(tmp_path):
    path = tmp_path / "m.h5"
    with Dataset.create(path, "mocap") as ds:
        ds.write_skeleton(default_skeleton())
        ds.write_clip(make_clip("a1", kind="attack", direction=2).replace(cleaning={"summary": {"filled": 3}}))
        ds.write_clip(make_clip("d1"))
        ds.make_splits(seed=0)
    with Dataset.open(path) as ds:
        ds.check()
        assert ds.skeleton == default_skeleton()
        c = ds.read_clip("a1")
        assert c.kind == "attack" and c.direction == 2 and c.cleaning == {"summary": {"filled": 3}}
        assert c.joint_pos.shape == (60, N_JOINTS, 3)
        summary = ds.summary()
    assert summary["clip_kinds"] == {"attack": 1, "defence": 1}
    assert summary["clips"][0]["cleaning"] == {"filled": 3}


def test_edit_is_atomic(tmp_path):
    path = tmp_path / "g.h5"
    with Dataset.create(path, "gestures") as ds:
        ds.write_stream(make_stream("a"))
    before = path.read_bytes()
    with pytest.raises(RuntimeError), Dataset.edit(path) as ds:
        ds.delete("a")
        raise RuntimeError("crash in the middle of an edit")
    assert path.read_bytes() == before
    assert not list(tmp_path.glob(".*tmp*"))
    with Dataset.edit(path) as ds:
        ds.write_stream(make_stream("b"))
        ds.delete("a")
    with Dataset.open(path) as ds:
        assert ds.names() == ["b"]


def test_create_refuses_to_overwrite(tmp_path):
    path = tmp_path / "g.h5"
    Dataset.create(path, "gestures").close()
    with pytest.raises(DatasetError, match="already exists"):
        Dataset.create(path, "gestures")


def test_write_rejects_invalid_streams(tmp_path):
    s = make_stream()
    bad_q = s.head.copy()
    bad_q[5, 3:] = np.nan
    with Dataset.create(tmp_path / "g.h5", "gestures") as ds:
        with pytest.raises(DatasetError, match="NaN"):
            ds.write_stream(s.replace(head=bad_q))
        with pytest.raises(DatasetError, match="label does not follow"):
            ds.write_stream(s.replace(label=np.zeros(s.n_frames)))
        with pytest.raises(DatasetError, match="overlap"):
            ds.write_stream(s.with_segments(make_segments([(10, 50, 1), (40, 60, 2)])))


def test_plain_h5py_file_following_schema_opens(tmp_path):
    """A file written with plain h5py from SCHEMA.md alone is a valid dataset."""
    path = tmp_path / "plain.h5"
    n = 50
    with h5py.File(path, "w") as f:
        f.attrs.update(format="touche", schema=1, kind="gestures", created="2026-01-01T00:00:00+00:00",
                       writer="hand", classes=json.dumps(list(CLASSES)))
        g = f.create_group("streams/take1")
        g.attrs.update(fps=90.0, subject="s", source="hand", started="2026-01-01T00:00:00+00:00",
                       height_m=1.8, handedness="left")
        g["t"] = np.arange(n) / 90.0
        pose = np.tile(np.array([0, 1.7, 0, 0, 0, 0, 1], np.float32), (n, 1))
        for k in ("head", "left", "right"):
            g[k] = pose
        g["tracked"] = np.ones((n, 3), bool)
        seg = np.zeros(1, dtype=[("start", "<i8"), ("stop", "<i8"), ("label", "i1"), ("prompted", "i1"), ("flags", "<u4")])
        seg[0] = (10, 21, 7, 7, 0)
        g["segments"] = seg
        label = np.zeros(n, np.int8)
        label[10:21] = 7
        prog = np.zeros(n, np.float32)
        prog[10:21] = np.linspace(0, 1, 11)
        g["label"], g["progress"], g["button"] = label, prog, label > 0
    with Dataset.open(path) as ds:
        ds.check()
        s = ds.read_stream("take1")
    assert s.handedness == "left" and s.class_counts()[7] == 1


def test_store_output_matches_schema_page(tmp_path):
    """What the store writes is what SCHEMA.md says, read back with plain h5py."""
    path = tmp_path / "g.h5"
    with Dataset.create(path, "gestures") as ds:
        ds.write_stream(make_stream())
        ds.make_splits()
    with h5py.File(path, "r") as f:
        assert f.attrs["format"] == "touche" and f.attrs["schema"] == 1 and f.attrs["kind"] == "gestures"
        assert json.loads(f.attrs["classes"]) == list(CLASSES)
        g = f["streams/s0"]
        for name, dtype, shape in (("t", "<f8", (900,)), ("head", "<f4", (900, 7)), ("tracked", "|b1", (900, 3)),
                                   ("button", "|b1", (900,)), ("label", "|i1", (900,)), ("progress", "<f4", (900,))):
            assert g[name].dtype.str == dtype and g[name].shape == shape
        assert g["segments"].dtype.names == ("start", "stop", "label", "prompted", "flags")
        assert {"fps", "subject", "source", "started", "height_m", "handedness"} <= set(g.attrs)
        assert [n.decode() for n in f["splits/train"][()]] == ["s0"]


def test_segment_flags_are_bits():
    assert SegmentFlag.TOO_SHORT | SegmentFlag.BAD == 17


def test_gesture_stream_from_segments_sets_button():
    s = make_stream()
    assert isinstance(s, GestureStream)
    assert s.button.sum() == 90 + 70
