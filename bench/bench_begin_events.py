"""Where a trained recogniser's begin events fall on a gestures file: inside the right strike,
just before its own strike's onset (the paper's matching rule counts those as false), inside
another class's strike, just after a strike (a rebound), or elsewhere.

    .venv/bin/python bench/bench_begin_events.py RUN DATA.h5

``--frontier``: the best begin F1 each latency allows. Every event setting of the trainer's
grid (``trainers.gesture.train.EVENT_GRID``) is scored on DATA itself, and for each bound on
the median latency the best F1 under it is printed with its setting, beside the run's own
setting. Chosen on the file it scores, the frontier is a ceiling for this network, not a
result: if a latency target is not on it, no event setting reaches it and only the network can.
"""

from __future__ import annotations

import argparse
import collections

import numpy as np

from touche import ToucheError
from touche.data import Dataset
from touche.runtime.recognizer import EventConfig, GestureRecognizer, opposite_class
from trainers.gesture.config import GestureConfig
from trainers.gesture.data import StreamData, prepare_stream
from trainers.gesture.evaluate import event_metrics
from trainers.gesture.train import grid_scores

BEFORE_S, AFTER_S = 0.2, 0.5
LATENCY_BOUNDS_MS = (100, 150, 200, 250, 300, float("inf"))


def kind_of(y: np.ndarray, frame: int, label: int, fps: float) -> str:
    """Where one begin of ``label`` at ``frame`` falls on the true classes ``y``."""
    if y[frame] == label:
        return "inside its strike"
    if y[frame] > 0:
        return "inside another class's strike"
    ahead, behind = np.flatnonzero(y[frame:] > 0), np.flatnonzero(y[:frame] > 0)
    if len(ahead) and ahead[0] <= BEFORE_S * fps and y[frame + ahead[0]] == label:
        return f"<= {BEFORE_S} s before its strike's onset"
    if len(behind) and frame - behind[-1] <= AFTER_S * fps:
        last = y[behind[-1]]
        return f"<= {AFTER_S} s after a strike, " + ("same class" if last == label else "opposite" if opposite_class(last) == label else "other class")
    return "elsewhere"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run")
    p.add_argument("data")
    p.add_argument("--frontier", action="store_true", help="the best F1 under each median latency, over the trainer's event grid")
    args = p.parse_args()
    rec = GestureRecognizer.load(args.run)
    cfg = GestureConfig.from_dict(rec.meta["config"])
    kinds: collections.Counter[str] = collections.Counter()
    runs: list[tuple[StreamData, np.ndarray, np.ndarray]] = []
    own: list[tuple[StreamData, list]] = []  # each stream with the run's own events
    with Dataset.open(args.data, kind="gestures") as ds:
        for name in ds.names():
            stream = ds.read_stream(name)
            s = prepare_stream(stream, cfg)
            rec.reset()
            out = rec.run(stream)
            kinds.update(kind_of(s.y, e.frame, e.label, stream.fps) for e in out["events"] if e.kind == "begin")
            runs.append((s, out["probs"], out["progress"]))
            own.append((s, out["events"]))
    for kind, n in kinds.most_common():
        print(f"{n:5d}  {kind}")
    if args.frontier and not any(len(s.segments) for s, _, _ in runs):
        print(f"\n{args.data}: no strikes, so no begins to score (the frontier needs labelled strikes)")
    elif args.frontier:
        print_frontier(runs, event_metrics(own), rec.events.config)


def frontier(runs: list[tuple[StreamData, np.ndarray, np.ndarray]]) -> tuple[list[tuple[float, dict, EventConfig | None]], tuple]:
    """Over :data:`EVENT_GRID`: (latency bound ms, the best metrics with a median latency under
    it, their setting) for each of :data:`LATENCY_BOUNDS_MS`, (bound, {}, None) where none is;
    and (metrics, setting) of the most strikes begun before half their progress."""
    scored = [(m, ec) for ec, m in grid_scores(runs) if np.isfinite(m["f1"]) and np.isfinite(m["median_latency_ms"])]
    out = []
    for bound in LATENCY_BOUNDS_MS:
        under = [(m, ec) for m, ec in scored if m["median_latency_ms"] <= bound]
        best = max(under, key=lambda r: (r[0]["f1"], -r[0]["median_latency_ms"]), default=({}, None))
        out.append((bound, *best))
    return out, max(scored, key=lambda r: (r[0]["before_half"], r[0]["f1"]), default=({}, None))


def print_frontier(runs: list[tuple[StreamData, np.ndarray, np.ndarray]], own: dict, own_config: EventConfig) -> None:
    def row(label: str, m: dict, ec: EventConfig | None) -> str:
        if ec is None:
            return f"{label:>12s}  no setting"
        return (f"{label:>12s}  F1 {m['f1']:.3f} at {m['median_latency_ms']:4.0f} ms  precision {m['precision']:.3f} "
                f"recall {m['recall']:.3f}  before half {m['before_half']}/{m['segments']}  (hold {ec.hold_frames}, confidence {ec.min_confidence}, rebound {ec.rebound_frames})")

    print("\nbegin F1 against median latency, every setting of the trainer's grid scored on this file (a ceiling):")
    print(row("run's own", own, own_config))
    bounds, most = frontier(runs)
    for bound, m, ec in bounds:
        print(row("any" if bound == float("inf") else f"<= {bound:.0f} ms", m, ec))
    print(row("most begun", *most), "(the most strikes begun before half their progress)")


if __name__ == "__main__":
    try:
        main()
    except ToucheError as e:  # a bad run folder or gestures file: one line naming it
        raise SystemExit(f"bench_begin_events: {e}") from None
