"""Sampler timing: deviation of each 90 Hz tick from its schedule (11.11 ms apart), and drops.

    xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python bench/bench_sampler.py   # 10 min per mode
    .venv/bin/python bench/bench_sampler.py --seconds 60                  # shorter
    .venv/bin/python bench/bench_sampler.py --seconds 60 --modes floor,page --model runs/RUN
    .venv/bin/python bench/bench_sampler.py --seconds 60 --modes floor,alone,page,page-normal,thread

Modes (all but the floor record a simulated session in real time into a temporary file; the
file is written by the writer process, as in the app):
  floor    the sampler's wait alone at SCHED_FIFO in its own process, no device and no file:
           the machine's own wake-up stalls, which no sampler can beat (the target's reference);
  alone    the sampler process at normal priority with no GUI at all;
  page     the Record page as the app runs it: 3D view and plots updating at 30 Hz, the sampler
           in its own process asking for SCHED_FIFO (falling back to nice -10, then normal), and
           with --model the recogniser judging every take beside it; needs a display: run under
           xvfb-run (or without DISPLAY: offscreen, no 3D view);
  page-normal  the same page with the sampler left at normal priority;
  thread   the same recorder in a thread of the GUI process: what the separate process avoids.
It prints p50 / p99 / max of |wake time - scheduled tick| in ms, late and dropped frames, the
load average around each mode, and, when both ran, the verdict for the page against
the floor of the same run (dropped <= floor's, p99 <= 0.3 ms). It never asserts timings.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from collector.record_model import RecordModel
from collector.session import SessionConfig, Subject


def _config(seconds: float) -> SessionConfig:
    return SessionConfig(reps=max(2, int(seconds / 2.5 / 8) + 2), countdown_s=1.0)


def run_alone(seconds: float, out: Path, priority: str = "normal") -> dict:
    model = RecordModel(config=_config(seconds), subject=Subject("bench"), out_path=out / f"alone-{priority}.h5",
                        max_seconds=seconds, priority=priority)
    model.start()
    while model.running:
        time.sleep(0.2)
        model.poll()
    model.close()
    if model.final_stats is None:
        raise SystemExit(f"sampler failed: {model.status.error}")
    return model.final_stats


def floor_child(seconds: float) -> None:
    """The floor (run in a child process): the sampler's wait and statistics, no device, no file.

    The same ``wait_until`` sleep-then-spin at SCHED_FIFO with the collector frozen, ticking at
    90 Hz for ``seconds``: the wake-up stalls of the machine itself, which no sampler beats.
    Prints the summary as one JSON line.
    """
    import gc
    import json

    from collector.recorder import RecorderStats, wait_until
    from collector.sampler import raise_priority

    priority = raise_priority("realtime")
    gc.freeze()
    stats = RecorderStats()
    fps, n = 90.0, int(seconds * 90)
    t0, i = time.monotonic(), 0
    while i < n:
        target = t0 + i / fps
        now = wait_until(target)
        deviation = now - target
        stats.add_deviation(deviation)
        missed = int(deviation * fps)  # whole ticks slept through, as the recorder counts them
        stats.dropped += missed
        stats.late += deviation > 0.5 / fps
        stats.frames += 1 + missed
        i += 1 + missed
    print(json.dumps(dict(stats.summary(), priority=priority)))


def run_floor(seconds: float) -> dict:
    import json
    import subprocess

    out = subprocess.run([sys.executable, __file__, "--floor-child", str(seconds)], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _app():
    from PySide6 import QtWidgets

    return QtWidgets.QApplication.instance() or QtWidgets.QApplication(sys.argv[:1])


def run_page(seconds: float, out: Path, scene: bool, priority: str = "normal", model_run: str | None = None) -> dict:
    from PySide6 import QtCore

    from collector.ui.record_page import RecordPage

    app = _app()
    model = RecordModel(config=_config(seconds), subject=Subject("bench"), out_path=out / f"page-{priority}.h5",
                        max_seconds=seconds, priority=priority)
    if model_run:
        model.set_recognizer(model_run)
    page = RecordPage(model, scene=scene)
    page.resize(1400, 820)
    page.show()
    page.start()
    model.poll()
    frames = {"n": 0}

    def check():
        frames["n"] += 1
        if model.status.state in ("finished", "error"):
            app.quit()

    timer = QtCore.QTimer()
    timer.timeout.connect(check)
    timer.start(100)
    app.exec()
    timer.stop()
    page.close()
    if model.final_stats is None:
        raise SystemExit(f"sampler failed: {model.status.error}")
    judged = sum(1 for k in model.takes if "recognised" in k)
    return dict(model.final_stats, priority=model.obtained_priority, **({"judged": judged} if model_run else {}))


def run_thread(seconds: float, out: Path) -> dict:
    """The recorder in a thread of the GUI process, with the page's widgets fed from it."""
    import numpy as np
    from PySide6 import QtCore

    from collector.devices.simulated import SimulatedDevice
    from collector.recorder import record_to_file
    from collector.session import Session
    from touche.geometry import blade_from_controller
    from touche.ui.live_plots import LivePlots

    app = _app()
    session = Session(config=_config(seconds), subject=Subject("bench"))
    ring = {"t": np.zeros(0), "right": np.zeros((0, 7)), "head": np.zeros((0, 7))}
    lock = threading.Lock()

    def on_block(i0, cols):
        with lock:
            ring["t"] = np.concatenate([ring["t"], cols["t"]])[-900:]
            ring["right"] = np.concatenate([ring["right"], cols["right"]])[-900:]
            ring["head"] = np.concatenate([ring["head"], cols["head"]])[-900:]

    result = {}

    def work():
        _, stats = record_to_file(SimulatedDevice(seed=0), session, out / "thread.h5", name="t",
                                  max_seconds=seconds, on_block=on_block)
        result["stats"] = stats.summary()

    plots = LivePlots([("upper hand (m)", ["x", "y", "z"]), ("head (m)", ["x", "y", "z"])])
    plots.resize(900, 500)
    plots.show()
    view = None  # plots only: a second top-level GL window upsets some Mesa builds

    def refresh():
        with lock:
            t, r, h = ring["t"].copy(), ring["right"].copy(), ring["head"].copy()
        if len(t):
            plots.set_data(t, {"upper hand (m)": r[:, :3], "head (m)": h[:, :3]})
            if view is not None:
                view.show_devices(h[-1], r[-1], r[-1], blade=blade_from_controller(r[-1]))
        if "stats" in result:
            app.quit()

    th = threading.Thread(target=work, daemon=True)
    th.start()
    timer = QtCore.QTimer()
    timer.timeout.connect(refresh)
    timer.start(33)
    app.exec()
    timer.stop()
    th.join()
    return result["stats"]


def _line(name: str, s: dict) -> str:
    return (f"{name:<12} frames {s['frames']:>6}  p50 {s['p50_ms']:6.3f} ms  p99 {s['p99_ms']:6.3f} ms  "
            f"max {s['max_ms']:7.3f} ms  late {s['late']:>4}  dropped {s['dropped']:>4}"
            + (f"   [sampler priority {s['priority']}]" if s.get("priority") else "")
            + (f"   [{s['judged']} takes judged by the recogniser]" if "judged" in s else "")
            + f"   [load {s['load'][0]:.2f} -> {s['load'][1]:.2f}]")


def verdict(page: dict, floor: dict, p99_target_ms: float = 0.3) -> str:
    """The target: dropped frames no more than the floor's, p99 within 0.3 ms."""
    drops_ok = page["dropped"] <= floor["dropped"]
    p99_ok = page["p99_ms"] <= p99_target_ms
    return (f"page against the floor of this run: dropped {page['dropped']} vs {floor['dropped']} "
            f"({'met' if drops_ok else 'NOT met'}: <= floor), p99 {page['p99_ms']:.3f} ms "
            f"({'met' if p99_ok else 'NOT met'}: <= {p99_target_ms} ms)")


MODES = ("floor", "alone", "page", "page-normal", "thread")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=float, default=600.0, help="stream seconds per mode (default 600)")
    p.add_argument("--modes", default="floor,alone,page", help=f"comma list of {', '.join(MODES)} (default floor,alone,page)")
    p.add_argument("--model", default=None, help="a gesture recogniser run folder: the page judges every take with it")
    p.add_argument("--no-scene", action="store_true", help="the Record page without its 3D view (no OpenGL)")
    p.add_argument("--floor-child", type=float, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.floor_child is not None:
        floor_child(args.floor_child)
        return
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    if bad := [m for m in modes if m not in MODES]:
        raise SystemExit(f"unknown mode(s) {', '.join(bad)}; modes are {', '.join(MODES)}")
    scene = not args.no_scene
    if not os.environ.get("DISPLAY") and os.environ.get("QT_QPA_PLATFORM") != "offscreen":
        os.environ["QT_QPA_PLATFORM"] = "offscreen"
        scene = False
        print("no DISPLAY: offscreen Qt, Record page without its 3D view (use xvfb-run for the full page)")
    print(f"sampler at 90 Hz (tick 11.111 ms), {args.seconds:.0f} s per mode, {os.cpu_count()} CPUs, "
          f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    runs = {
        "floor": lambda out: run_floor(args.seconds),
        "alone": lambda out: run_alone(args.seconds, out),
        "page": lambda out: run_page(args.seconds, out, scene, priority="realtime", model_run=args.model),
        "page-normal": lambda out: run_page(args.seconds, out, scene, priority="normal"),
        "thread": lambda out: run_thread(args.seconds, out),
    }
    results = {}
    with tempfile.TemporaryDirectory() as d:
        for mode in modes:
            before = os.getloadavg()[0]
            results[mode] = dict(runs[mode](Path(d)))
            results[mode]["load"] = (before, os.getloadavg()[0])
            print(_line(mode, results[mode]), flush=True)
    if "page" in results and "floor" in results:
        print(verdict(results["page"], results["floor"]))
    print(f"load average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
