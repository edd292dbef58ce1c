"""Shared rings: a layout declared once, rows written by one process and read by another."""

from __future__ import annotations

import numpy as np
import pytest

from touche.live import RingError, RingLayout, SharedRing, new_ring_path

LAYOUT = RingLayout(columns=(("t", 1), ("pose", 7), ("flag", 1)), status=("state", "frames"))


def test_rows_round_robin_and_status(tmp_path):
    path = tmp_path / "r.ring"
    w = SharedRing(path, LAYOUT, rows=8, create=True)
    r = SharedRing(path, LAYOUT, rows=8)
    assert r.count == 0 and len(r.latest(5)["t"]) == 0
    for i0 in range(0, 12, 3):
        t = np.arange(i0, i0 + 3, dtype=float)
        w.write(i0, {"t": t, "pose": np.repeat(t[:, None], 7, axis=1), "flag": t % 2, "ignored": t})
    w.set_status(state=3, frames=12)
    got = r.latest(20)
    assert r.count == 12 and list(got["t"]) == list(range(4, 12))  # the last 8 rows, oldest first
    assert got["pose"].shape == (8, 7) and (got["pose"][:, 6] == got["t"]).all()
    assert r.status() == {"state": 3.0, "frames": 12.0} and r.get("frames") == 12
    r.close()
    w.unlink()
    assert not path.exists()


def test_attach_checks_the_layout_and_creation_is_exclusive(tmp_path):
    path = new_ring_path("test")
    w = SharedRing(path, LAYOUT, rows=4, create=True)
    try:
        with pytest.raises(RingError):
            SharedRing(path, LAYOUT, rows=5)
        with pytest.raises(RingError):
            SharedRing(path, RingLayout(columns=(("t", 1), ("pose", 8)), status=("state", "frames")), rows=4)
        with pytest.raises(FileExistsError):
            SharedRing(path, LAYOUT, rows=4, create=True)
    finally:
        w.unlink()
    with pytest.raises(ValueError):
        RingLayout(columns=(("t", 1), ("t", 2)))
