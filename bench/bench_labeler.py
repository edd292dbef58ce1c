"""Labeler on a 10-hour gestures stream (3.24 M frames): time to first paint, redraw times.

Run: ``.venv/bin/python bench/bench_labeler.py [--hours 10] [--3d]`` (offscreen Qt unless a
display is set and --3d is given). It writes the stream to a temporary file, opens it in the
Labeler window and measures

- open: from ``LabelerWindow(path)`` to the end of the first synchronous paint;
- redraw while scrolling (10 % of a 30 s view per step) and while zooming (x1.5 per step from
  30 s out to the whole stream and back), each step = model change + a synchronous repaint of
  the timeline; before and after the background overview is filled; and a playback tick;
- baseline, in the same process: the naive way (read the visible slice in full and hand every
  sample to pyqtgraph) at a few zoom levels, and the ratio.

It prints measurements; it asserts nothing about timings.
"""

from __future__ import annotations

import argparse
import gc
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def make_file(path: Path, hours: float) -> int:
    from scipy.spatial.transform import Rotation

    from touche.data import Dataset, GestureStream, make_segments

    fps = 90.0
    n = int(round(hours * 3600 * fps))
    t = np.arange(n) / fps
    rng = np.random.default_rng(0)
    starts = np.arange(90, n - 200, 180)  # a gesture every 2 s, 0.6-1.0 s long
    lengths = rng.integers(54, 90, starts.size)
    labels = rng.integers(1, 9, starts.size)
    rows = [(int(a), int(a + k), int(c)) for a, k, c in zip(starts, lengths, labels)]
    q = Rotation.from_euler("x", 0.6).as_quat().astype(np.float32)
    poses = []
    for dev, base in (("head", (0, 1.7, 0)), ("left", (0.17, 0.98, -0.3)), ("right", (0.25, 1.1, -0.35))):
        p = np.empty((n, 7), np.float32)
        p[:, :3] = base
        p[:, 3:] = q
        if dev != "head":
            p[:, 0] += 0.25 * np.sin(t * 3.1).astype(np.float32)
            p[:, 1] += 0.25 * np.cos(t * 2.3).astype(np.float32)
        p[:, :3] += rng.normal(0, 0.002, (n, 3)).astype(np.float32)
        poses.append(p)
    tracked = np.ones((n, 3), bool)
    tracked[n // 3: n // 3 + 400, 2] = False
    s = GestureStream.from_segments("ten_hours", t, *poses, make_segments(rows), tracked=tracked, subject="s01",
                                    source="bench")
    with Dataset.create(path, "gestures", overwrite=True) as ds:
        ds.write_stream(s)
    return n


CPU_MS: list[float] = []  # process CPU time of each timed call, next to its wall time


def timed(fn) -> float:
    c0, t0 = time.process_time(), time.perf_counter()
    fn()
    CPU_MS.append((time.process_time() - c0) * 1000.0)
    return (time.perf_counter() - t0) * 1000.0


def describe(ms: list[float]) -> str:
    cpu = CPU_MS[-len(ms):]
    ms = sorted(ms)
    p95 = ms[min(len(ms) - 1, int(round(0.95 * (len(ms) - 1))))]
    return (f"wall median {statistics.median(ms):6.1f} ms  p95 {p95:6.1f} ms  max {ms[-1]:6.1f} ms;"
            f"  cpu median {statistics.median(cpu):5.1f} ms  (n={len(ms)})")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=10.0)
    ap.add_argument("--3d", dest="three_d", action="store_true", help="include the 3D view (needs a display with GL)")
    ap.add_argument("--keep", help="write the stream here instead of a temporary file")
    args = ap.parse_args()
    if not args.three_d:
        os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from touche.ui.application import application

    app = application([])
    import pyqtgraph as pg
    from labeler.ui.window import LabelerWindow

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(args.keep) if args.keep else Path(tmp) / "ten_hours.h5"
        t0 = time.perf_counter()
        if not path.exists():
            n = make_file(path, args.hours)
        else:
            from touche.data import Dataset

            with Dataset.open(path) as ds:
                n = ds.n_frames(ds.names()[0])
        print(f"load average before: {' '.join(f'{v:.1f}' for v in os.getloadavg())} on {os.cpu_count()} CPUs")
        print(f"stream: {n:,} frames ({n / 90 / 3600:.2f} h at 90 fps), file {path.stat().st_size / 1e6:.0f} MB, "
              f"written in {time.perf_counter() - t0:.1f} s")

        t0 = time.perf_counter()
        w = LabelerWindow(path, with_3d=args.three_d, ask_on_close=False)
        w.fill_timer.stop()  # measured separately below
        w.resize(1400, 900)
        w.show()
        w.repaint()
        app.processEvents()
        open_ms = (time.perf_counter() - t0) * 1000
        print(f"open to first paint: {open_ms:.0f} ms  (target <= 2000 ms)")
        m, view = w.model, w.timeline

        def step(change) -> float:
            ms = timed(lambda: (change(), view.repaint()))  # model change, then one synchronous paint
            app.processEvents()  # outside the timing: whatever else was queued
            return ms

        def scroll_and_zoom(label: str) -> None:
            m.set_view(3600.0, 3630.0)
            view.repaint()
            scroll = [step(lambda: m.scroll(0.1)) for _ in range(60)]
            print(f"  scroll 30 s view ({label}):  {describe(scroll)}")
            m.set_view(3600.0, 3630.0)
            zoom = []
            while m.x1 - m.x0 < m.duration * 0.999:
                zoom.append(step(lambda: m.zoom(1 / 1.5)))
            while m.x1 - m.x0 > 31:
                zoom.append(step(lambda: m.zoom(1.5)))
            print(f"  zoom 30 s <-> {m.duration / 3600:.0f} h ({label}): {describe(zoom)}")
            m.show_all()
            wide = [step(lambda: m.scroll(0.0) or m.set_view(m.x0, m.x1)) for _ in range(5)]
            m.set_view(0, 2 * 3600.0)
            wide += [step(lambda: m.scroll(0.05)) for _ in range(20)]
            print(f"  scroll a 2 h view ({label}): {describe(wide[5:])}")

        print("redraws, overview not filled yet (gaps where unread):")
        scroll_and_zoom("cold")
        t_fill = timed(lambda: [None for _ in iter(lambda: m.fill_overview(64), 0)])
        print(f"overview of the whole stream filled in {t_fill:.0f} ms (idle-time work in the app)")
        print("redraws, overview filled:")
        scroll_and_zoom("warm")

        m.set_view(3600.0, 3630.0)
        m.set_playhead(int(3600 * 90))
        m.set_playing(True)
        ticks = [step(lambda: m.advance(1 / 60)) for _ in range(120)]
        m.set_playing(False)
        print(f"  playback tick at 60 Hz (playhead, readout{', 3D view' if args.three_d else ''}): {describe(ticks)}")

        # baseline: read the visible slice in full and draw every sample
        print("baseline (read the whole visible slice, draw every sample):")
        plot = pg.PlotWidget()
        plot.resize(1200, 200)
        plot.show()
        curves = [plot.plot(pen=c) for c in ("r", "g", "b") * 3]
        for span in (30.0, 600.0, 3600.0, m.duration):
            m.set_view(0, span)
            f0, f1 = m.view_frames()

            def naive(f0=f0, f1=f1) -> None:
                x = np.arange(f0, f1) / 90.0
                for j, field in enumerate(("right", "left", "head")):
                    data = w.session.read("ten_hours", field, f0, f1)
                    for k in range(3):
                        curves[3 * j + k].setData(x, data[:, k])
                app.processEvents()  # pyqtgraph paints its scene here
                plot.repaint()

            base = timed(naive)
            gc.collect()  # the naive reads leave hundreds of MB behind; do not bill them to the next paint
            ours = statistics.median([step(lambda: m.set_view(m.x0 + 1e-3, m.x1 + 1e-3)) for _ in range(3)])
            print(f"  view {span / 60:7.1f} min: baseline {base:8.1f} ms, labeler {ours:6.1f} ms, ratio {base / max(ours, 1e-3):6.1f}x")
        w.close()
    print(f"load average after: {' '.join(f'{v:.1f}' for v in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
