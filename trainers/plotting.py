"""Matplotlib figures on the Agg canvas, without touching the global backend (torch-free)."""

from __future__ import annotations


def figure(w: float, h: float, dpi: int = 100):
    """A figure of ``w`` × ``h`` inches that ``fig.savefig(path)`` writes as PNG."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), dpi=dpi)
    FigureCanvasAgg(fig)
    return fig
