"""Plain Qt widgets of the Record page (offscreen): the prompt arrow, the live plots, the ring."""

from __future__ import annotations

import numpy as np
import pytest

from collector.sampler import RING
from touche.data.schema import CLASS_DIRECTIONS
from touche.live import RingError, SharedRing


def test_prompt_arrow_points_the_strike_direction(qtbot):
    from PySide6.QtGui import QImage

    from collector.ui.record_widgets import PromptWidget

    w = PromptWidget()
    qtbot.addWidget(w)
    w.resize(300, 300)

    def head_leads(label):
        """The arrow head (wide) lies on the class direction's side, the narrow tail opposite."""
        w.set_prompt(label, "", active=True)
        img = w.grab().toImage().convertToFormat(QImage.Format.Format_RGB32)
        a = np.frombuffer(img.constBits(), np.uint8, count=img.sizeInBytes()).reshape(img.height(), -1, 4)
        green = (a[..., 1].astype(int) - a[..., 2].astype(int)) > 60  # the arrow is green
        ys, xs = np.nonzero(green)
        cx, cy = xs.mean(), ys.mean()
        dx, dy = CLASS_DIRECTIONS[label]
        along = (xs - cx) * dx - (ys - cy) * dy  # screen y grows downwards
        across = np.abs((xs - cx) * dy + (ys - cy) * dx)
        r = np.abs(along).max()
        return across[along > 0.4 * r].max() > 2 * across[along < -0.4 * r].max()

    assert all(head_leads(label) for label in range(1, 9))


def test_live_plots_show_the_last_window(qtbot):
    from touche.ui.live_plots import LivePlots

    plots = LivePlots([("a", ["x", "y"]), ("b", ["z"])], window_s=2.0)
    qtbot.addWidget(plots)
    t = np.arange(900) / 90.0
    plots.set_data(t, {"a": np.column_stack([np.sin(t), np.cos(t)]), "b": t[:, None]})
    x, y = plots.curves["a"][1].getData()
    assert x[0] >= t[-1] - 2.0 - 1e-9 and x[-1] == t[-1]
    np.testing.assert_allclose(y, np.cos(x))
    lo, hi = plots.plots["a"].viewRange()[0]
    assert lo == pytest.approx(t[-1] - 2.0) and hi == pytest.approx(t[-1])
    assert plots.plots["a"].ctrl.downsampleCheck.isChecked() or plots.curves["a"][0].opts["autoDownsample"] is not None
    plots.clear()
    assert len(plots.curves["b"][0].getData()[0] or []) == 0


def test_the_sampler_ring_carries_the_recorder_blocks(tmp_path):
    # the recorder's block (every column the ring declares, plus the ones it does not) goes in whole
    w = SharedRing(tmp_path / "ring", RING, rows=10, create=True)
    r = SharedRing(tmp_path / "ring", RING, rows=10)
    for i0 in range(0, 15, 5):
        k = 5
        cols = {"t": (i0 + np.arange(k)) / 90, "head": np.full((k, 7), i0), "left": np.zeros((k, 7)),
                "right": np.ones((k, 7)), "tracked": np.ones((k, 3)), "button": np.zeros(k), "label": np.full(k, 3),
                "frame_flags": np.full(k, 2), "progress": np.zeros(k)}
        w.write(i0, cols)
    got = r.latest(8)
    np.testing.assert_allclose(got["t"], np.arange(7, 15) / 90)
    assert got["head"].shape == (8, 7) and got["label"].tolist() == [3] * 8 and got["frame_flags"].tolist() == [2] * 8
    assert r.latest(100)["t"].shape == (10,)  # never more than the ring holds
    w.set_status(state=3, takes_done=2)
    assert r.status()["takes_done"] == 2
    with pytest.raises(RingError, match="not a ring"):
        SharedRing(tmp_path / "ring", RING, rows=11)
    r.close()
    w.unlink()
