"""The Qt-free browser and timeline models: filters, visible-slice envelopes, label raster."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from labeler.browser import BrowserModel
from labeler.edits import EditSession
from labeler.timeline import BIN, BIN2, BLOCK, TimelineModel
from tests.labeler.synth import gesture_stream, mocap_file, write_gestures


@pytest.fixture
def session(tmp_path: Path):
    path = tmp_path / "g.h5"
    write_gestures(path, [gesture_stream("a"), gesture_stream("b", plan=[(3, 60), (3, 60)], subject="s02")])
    with EditSession(path) as s:
        yield s


def test_browser_rows_and_filters(session) -> None:
    b = BrowserModel(session)
    assert [r.name for r in b.rows()] == ["a", "b"]
    assert b.subjects() == ["s01", "s02"]
    b.set_filter(subject="s02")
    assert [r.name for r in b.rows()] == ["b"]
    b.set_filter(subject="", cls="up")
    assert [r.name for r in b.rows()] == ["a"]
    b.set_filter(cls="")
    session.mark_stream_bad("b")
    session.mark_segment_bad("a", 0)
    b.set_filter(flag="bad")
    assert [r.name for r in b.rows()] == ["a", "b"] and "bad" in b.flags()
    session.undo()
    assert [r.name for r in b.rows()] == ["b"]
    b.set_filter(flag="unflagged")
    assert [r.name for r in b.rows()] == ["a"]
    row = b.all_rows()[1]
    assert row.class_counts["right"] == 2 and row.segments == 2
    assert row.seconds == pytest.approx(row.frames / 90)


def test_mocap_browser(tmp_path: Path) -> None:
    path = tmp_path / "m.h5"
    mocap_file(path)
    with EditSession(path) as s:
        b = BrowserModel(s)
        assert [(r.name, r.kind) for r in b.rows()] == [("clip0", "defence"), ("clip1", "attack")]
        b.set_filter(flag="still_missing")
        assert [r.name for r in b.rows()] == ["clip1"]
        b.set_filter(flag="", cls="right")
        assert [r.name for r in b.rows()] == ["clip1"]
        t = TimelineModel(s, "clip1")
        _x, lo, _hi = t.envelope(0, 100)
        assert lo.shape[1] == 3 and np.allclose(lo[:, 1], 1.6)


def _long_stream_file(tmp_path: Path, n: int) -> Path:
    path = tmp_path / "long.h5"
    rows = [(k, k + 50, 1 + (k // 200) % 8) for k in range(100, n - 100, 200)]
    from touche.data import GestureStream

    t = np.arange(n) / 90.0
    pose = np.zeros((n, 7), np.float32)
    pose[:, 6] = 1
    pose[:, 0] = np.sin(np.arange(n) / 500.0)
    write_gestures(path, [GestureStream.from_segments("long", t, pose, pose, pose, rows)])
    return path


def test_envelope_reads_only_the_view_and_matches_the_data(tmp_path: Path) -> None:
    n = 40 * BLOCK + 123
    path = _long_stream_file(tmp_path, n)
    x_all = np.sin(np.arange(n) / 500.0).astype(np.float32)
    with EditSession(path) as s:
        calls = []
        real = s.read
        s.read = lambda *a, **k: calls.append(a[2:4]) or real(*a, **k)
        m = TimelineModel(s, "long", window_s=60)
        x, lo, hi = m.envelope(0, 50)  # 5400 frames in 50 bins
        assert len(x) == 50 and all(z <= 2 * BLOCK for _, z in calls)
        f0, f1 = m.view_frames()
        edges = np.unique(np.linspace(0, f1 - f0, 51).astype(int))
        np.testing.assert_allclose(lo[:, 0], np.minimum.reduceat(x_all[f0:f1], edges[:-1]), atol=1e-6)
        np.testing.assert_allclose(hi[:, 0], np.maximum.reduceat(x_all[f0:f1], edges[:-1]), atol=1e-6)
        # zoomed right in: the frames themselves
        m.set_view(10.0, 10.2)
        x, lo, hi = m.envelope(0, 400)
        assert np.array_equal(lo, hi) and x[0] == pytest.approx(900 / 90)
        # zoomed out: the overview has gaps (NaN) until filled, then equals the data
        m.show_all()
        x, lo, hi = m.envelope(0, 200)
        assert np.isnan(lo[:, 0]).any()
        while m.fill_overview(8):
            pass
        assert m.overview_complete()
        x, lo, hi = m.envelope(0, 200)
        assert not np.isnan(lo).any()
        assert lo[:, 0].min() == pytest.approx(x_all.min(), abs=1e-6) and hi[:, 0].max() == pytest.approx(x_all.max(), abs=1e-6)
        # each bin's envelope covers the frames it spans (to BIN granularity)
        k = 57
        a, z = int(round(x[k] * 90)), int(round(x[k + 1] * 90))
        assert lo[k, 0] <= x_all[a:z].min() + 1e-6 and hi[k, 0] >= x_all[a:z].max() - 1e-6
        assert (z - a) % BIN == 0
        # the coarse level (whole-stream views with thousands of frames per bin)
        x, lo, hi = m.envelope(0, 40)
        assert (x[1] - x[0]) * 90 >= BIN2 and not np.isnan(lo).any()
        assert lo[:, 0].min() == pytest.approx(x_all.min(), abs=1e-6) and hi[:, 0].max() == pytest.approx(x_all.max(), abs=1e-6)
        for k in range(len(x) - 1):
            a, z = int(round(x[k] * 90)), int(round(x[k + 1] * 90))
            assert lo[k, 0] <= x_all[a:z].min() + 1e-6 and hi[k, 0] >= x_all[a:z].max() - 1e-6


def test_label_raster_and_progress_envelope(tmp_path: Path) -> None:
    n = 20 * BLOCK
    path = _long_stream_file(tmp_path, n)
    with EditSession(path) as s:
        m = TimelineModel(s, "long")
        m.show_all()
        cls, idx = m.label_raster(300)  # 81920 frames, 273 frames per pixel: every pixel holds a segment
        seg = s.segments("long")
        assert (cls[1:-1] > 0).all() and np.array_equal(cls[idx >= 0], seg["label"][idx[idx >= 0]])
        _, lo, hi = m.progress_envelope(300)
        assert (hi[1:-1] == 1).all() and (lo == 0).all()
        # zoomed in, progress is exact and follows the hand edit
        a, z = int(seg["start"][3]), int(seg["stop"][3])
        s.edit_progress("long", a + 10, 0.9)
        m.set_view(a / 90, z / 90)
        _x, lo, hi = m.progress_envelope(1000)
        f0, _ = m.view_frames()
        assert lo[a + 10 - f0] == pytest.approx(0.9)
        cls, idx = m.label_raster(100)
        assert (idx[5:-5] == 3).all()
        assert m.visible_segments()[0] <= 3 < m.visible_segments()[1]


def test_playhead_playback_loop_and_selection(session) -> None:
    m = TimelineModel(session, "a", window_s=5)
    heard = []
    m.subscribe(heard.append)
    m.select(2)
    seg = session.segments("a")
    assert m.playhead == seg["start"][2] and "selection" in heard
    m.set_loop(True)
    m.set_playing(True)
    m.set_speed(2.0)
    length = int(seg["stop"][2] - seg["start"][2])
    m.advance(length / 90 / 2 + 0.01)  # at double speed: past the end, back to the start
    assert seg["start"][2] <= m.playhead < seg["stop"][2]
    m.select(-1)
    m.set_loop(False)
    m.advance(1e6)
    assert m.playhead == m.n_frames - 1 and not m.playing
    m.set_playhead(0)
    m.select_next(1)
    assert m.selected == 0
    m.step(5)
    assert m.playhead == seg["start"][0] + 5
    m.zoom(2.0)
    assert m.x1 - m.x0 == pytest.approx(2.5)
