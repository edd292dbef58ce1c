"""Where a trained recogniser's begin events fall on a gestures file: inside the right strike,
just before its own strike's onset (the paper's matching rule counts those as false), inside
another class's strike, just after a strike (a rebound), or elsewhere.

    .venv/bin/python bench/bench_begin_events.py RUN DATA.h5
"""

from __future__ import annotations

import argparse
import collections

import numpy as np

from touche.data import Dataset
from touche.runtime.recognizer import GestureRecognizer, opposite_class
from trainers.gesture.config import GestureConfig
from trainers.gesture.data import prepare_stream

BEFORE_S, AFTER_S = 0.2, 0.5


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
    args = p.parse_args()
    rec = GestureRecognizer.load(args.run)
    cfg = GestureConfig.from_dict(rec.meta["config"])
    kinds: collections.Counter[str] = collections.Counter()
    with Dataset.open(args.data, kind="gestures") as ds:
        for name in ds.names():
            stream = ds.read_stream(name)
            y = prepare_stream(stream, cfg).y
            rec.reset()
            kinds.update(kind_of(y, e.frame, e.label, stream.fps) for e in rec.run(stream)["events"] if e.kind == "begin")
    for kind, n in kinds.most_common():
        print(f"{n:5d}  {kind}")


if __name__ == "__main__":
    main()
