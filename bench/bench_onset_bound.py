"""How early any begin can come on a gestures file: an ideal detector that reads the blade's motion.

    .venv/bin/python bench/bench_onset_bound.py DATA.h5

The button marks a strike's onset; nothing a recogniser reads shows the press itself, only
the blade's motion after it. This bench asks how early the motion tells that a strike has
begun. Per labelled strike, an ideal detector fires one begin of the right class at the first
frame at which the blade tip's speed passes a share of the strike's own peak, counted from
the stillest moment near the press (the wind-up's turn into the cut). It is given what no
real detector has, which makes every row a ceiling:

- the strike's class and its peak speed, before they happen;
- where to look: the stillest frame near the press (``REST_WINDOW_S``);
- the tip's speed smoothed the segmenter's way, a centred Gaussian that sees future frames.

The begins are scored as the recogniser's are (``trainers.gesture.evaluate.event_metrics``):
a begin before the press is false, and its strike then has none. For each share, the F1 and
the median latency; then, for each bound on the latency, the best share under it. A latency
target off this table cannot be met by any recogniser on this data, only by data in which
the motion shows the press sooner.

It assumes that a strike starts from rest, as the virtual player's did before its wind-up
flowed into the cut (``StrikeRanges.flow``, ``docs/virtual-player.md``). On a player whose
blade never stops there is no still frame to count from: on the demo's held-out players the
detector then fires before the press on about one strike in six (precision 0.84), and the
rows bound nothing. A rule from the tip's velocity along the strike's travel, tried instead,
fired later than the recogniser itself (``docs/notes/issue-15-strikes.md``, part 7).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from collector.strike_segments import SegmentConfig, speed, tip_in_view
from touche import ToucheError
from touche.data import Dataset, GestureStream
from touche.runtime.recognizer import GestureEvent
from trainers.gesture.config import GestureConfig
from trainers.gesture.data import StreamData, prepare_stream
from trainers.gesture.evaluate import event_metrics

# the stillest frame from this long before the press to this long after it: the wind-up's turn into
# the cut (the virtual player presses 0.1 s before to 0.06 s after the cut starts: collector.virtual_player)
REST_WINDOW_S = (0.07, 0.11)
SHARES = (0.0, 0.02, 0.03, 0.05, 0.075, 0.1, 0.15, 0.2, 0.3)  # of the strike's peak tip speed
LATENCY_BOUNDS_MS = (100, 150, 200, float("inf"))


def tip_speed(stream: GestureStream) -> np.ndarray:
    """(N,) the blade tip's speed in the player's view, smoothed as the segmenter smooths it."""
    return speed(tip_in_view(stream), stream.fps, SegmentConfig().smooth_s)


def ideal_begins(sp: np.ndarray, s: StreamData, share: float) -> list[GestureEvent]:
    """One begin per kept strike of ``s`` (tip speed ``sp``): its class, at the first frame from
    the stillest one near its press at which the tip is faster than ``share`` of the strike's peak."""
    before, after = (int(round(w * s.fps)) for w in REST_WINDOW_S)
    out = []
    for row in s.segments:
        a, b, label = int(row["start"]), int(row["stop"]), int(row["label"])
        if label <= 0 or b <= a:
            continue
        lo, hi = max(0, a - before), min(len(sp), a + after + 1)
        rest = lo + int(np.argmin(sp[lo:hi]))
        faster = np.flatnonzero(sp[rest:b] > share * float(sp[a:b].max()))
        if faster.size:
            f = rest + int(faster[0])
            out.append(GestureEvent("begin", label, f, float(s.p[f]), 1.0))
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("data", help="a gestures file with button-labelled strikes (a virtual player's, a collector's)")
    args = p.parse_args()
    cfg = GestureConfig()
    pairs: list[tuple[np.ndarray, StreamData]] = []  # each stream's tip speed, its targets
    with Dataset.open(args.data, kind="gestures") as ds:
        for name in ds.names():
            stream = ds.read_stream(name)
            pairs.append((tip_speed(stream), prepare_stream(stream, cfg)))
    if not any(len(s.segments) for _, s in pairs):
        raise SystemExit(f"bench_onset_bound: {args.data}: no strikes, so no begins to bound")
    print(f"{args.data}: {sum(len(s.segments) for _, s in pairs)} strikes in {len(pairs)} streams")
    print("the ideal detector fires when the tip passes a share of its peak, from the stillest frame near the press:")
    rows = []
    for share in SHARES:
        m = event_metrics([(s, ideal_begins(sp, s, share)) for sp, s in pairs])
        rows.append((share, m))
        print(f"  {share:6.1%} of the peak  F1 {m['f1']:.3f}  median latency {m['median_latency_ms']:4.0f} ms  "
              f"precision {m['precision']:.3f}  recall {m['recall']:.3f}")
    print("the best F1 under each bound on the median latency (a ceiling for any recogniser):")
    for bound in LATENCY_BOUNDS_MS:
        under = [(share, m) for share, m in rows if np.isfinite(m["median_latency_ms"]) and m["median_latency_ms"] <= bound]
        label = "any" if bound == float("inf") else f"<= {bound:.0f} ms"
        if not under:
            print(f"  {label:>10s}  no share")
            continue
        share, m = max(under, key=lambda r: (r[1]["f1"], -r[1]["median_latency_ms"]))
        print(f"  {label:>10s}  F1 {m['f1']:.3f} at {m['median_latency_ms']:4.0f} ms  ({share:.1%} of the peak)")


if __name__ == "__main__":
    try:
        main()
    except ToucheError as e:  # a bad gestures file: one line naming it
        raise SystemExit(f"bench_onset_bound: {e}") from None
