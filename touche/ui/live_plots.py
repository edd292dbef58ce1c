"""``LivePlots``: scrolling plots of live signals (a reusable widget).

Following pyqtgraph's ``examples/scrollingPlots.py``: the acquisition fills a buffer elsewhere
(here the sampler's shared ring); a GUI timer reads the latest window and calls
:meth:`LivePlots.set_data`, which only calls ``setData`` on curves with
``setDownsampling(mode="peak")`` and ``setClipToView(True)``. The widget holds no model.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pyqtgraph as pg
from PySide6 import QtWidgets

from touche.ui.forms import bare_column

PALETTE = ((255, 110, 90), (110, 220, 120), (90, 150, 255), (240, 210, 80), (200, 120, 255), (160, 160, 160))


class LivePlots(QtWidgets.QWidget):
    """Stacked plots sharing one time axis; each plot has named curves.

    ``groups`` is a list of (title, [curve names]); :meth:`set_data` takes the time axis (N,)
    and, per group title, an (N, k) array for its k curves.
    """

    def __init__(self, groups: Sequence[tuple[str, Sequence[str]]], *, window_s: float = 8.0,
                 parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.window_s = float(window_s)
        _, layout = bare_column(self)
        self.graphics = pg.GraphicsLayoutWidget()
        self.graphics.setBackground((24, 26, 32))
        layout.addWidget(self.graphics)
        self.plots: dict[str, pg.PlotItem] = {}
        self.curves: dict[str, list[pg.PlotDataItem]] = {}
        first = None
        for row, (title, names) in enumerate(groups):
            plot = self.graphics.addPlot(row=row, col=0)
            plot.setTitle(title, size="9pt")
            plot.showGrid(x=True, y=True, alpha=0.2)
            plot.setDownsampling(mode="peak")
            plot.setClipToView(True)
            plot.setMenuEnabled(False)
            plot.addLegend(offset=(4, 4), labelTextSize="8pt", verSpacing=-6)
            if first is None:
                first = plot
            else:
                plot.setXLink(first)
            self.plots[title] = plot
            self.curves[title] = [
                plot.plot(pen=pg.mkPen(PALETTE[i % len(PALETTE)], width=1.5), name=name) for i, name in enumerate(names)
            ]

    def set_data(self, t: np.ndarray, values: dict[str, np.ndarray | tuple[np.ndarray, np.ndarray]]) -> None:
        """Show the last ``window_s`` seconds of ``values`` (title -> (N, k) over ``t`` (N,), or
        title -> ``(t_g, (M, k))`` for a group sampled on its own times, such as a signal that
        lags the others); the window ends at ``t[-1]``."""
        t = np.asarray(t, dtype=np.float64)
        if t.size == 0:
            return
        end = t[-1]
        for title, curves in self.curves.items():
            if title not in values:
                continue
            tg, v = values[title] if isinstance(values[title], tuple) else (t, values[title])
            tg = np.asarray(tg, dtype=np.float64)
            keep = tg >= end - self.window_s
            v = np.asarray(v, dtype=np.float64).reshape(len(tg), -1)[keep]
            for k, curve in enumerate(curves):
                curve.setData(tg[keep], v[:, k])
        first = next(iter(self.plots.values()))
        first.setXRange(max(0.0, end - self.window_s), max(end, self.window_s), padding=0)

    def clear(self) -> None:
        for curves in self.curves.values():
            for c in curves:
                c.setData([], [])
