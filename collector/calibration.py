"""The virtual player against real strikes: both sides measured by one rule.

The real side is the two-handed sword motion in ``../shared/data`` (``REAL_CLIPS``), turned
into streams by ``collector.mocap.to_stream``; the virtual side is the players of a sample
recipe. Both go through the same segmenter (``collector.strike_segments``) and the same
measures (``collector.strike_stats``). ``bench/bench_calibration.py`` prints and plots them;
``docs/virtual-player.md`` shows the result.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from collector.mocap.mapping import load_mapping
from collector.mocap.to_stream import convert_file
from collector.sample import load_recipe, player_stream
from collector.strike_segments import find_strikes
from collector.strike_stats import StrikeTable
from collector.virtual_player import StrikeRanges
from touche.data import GestureStream

# (file under ../shared/data, mapping): the sword motion the player is fitted to. 002_05 (CMU
# subject 02's punches, no sword) is kept out: it is the non-strike contrast.
REAL_CLIPS = (
    ("real-strikes/cmu-swordplay/002_07.bvh", "character_creator"),
    ("real-strikes/cmu-swordplay/002_08.bvh", "character_creator"),
    ("real-strikes/cmu-swordplay/002_09.bvh", "character_creator"),
    ("bvh/dataset-1_slash_normal_001.bvh", "bandai_namco"),
)


def real_streams(shared: str | os.PathLike) -> list[GestureStream]:
    """The real clips as 90 Hz streams with proposed strikes (the ones present)."""
    out = []
    for rel, mapping in REAL_CLIPS:
        path = Path(shared) / rel
        if path.exists():
            conv = convert_file(path, load_mapping(mapping))
            if conv.error:
                raise RuntimeError(conv.error)
            out += conv.streams
    return out


def table_of(streams: list[GestureStream], *, takes_only: bool = False) -> StrikeTable:
    """The measures of the strikes the segmenter finds; with ``takes_only`` only those within a
    take of the stream (a virtual player's button segments: its wind-ups and recoveries,
    which the segmenter sometimes proposes too, are left out, as a curator would)."""
    table = StrikeTable()
    for s in streams:
        found = find_strikes(s)
        if takes_only:
            found = found[[_in_a_take(p, s.segments) for p in found]]
        table.add(s, found)
    return table


def _in_a_take(p: np.void, takes: np.ndarray) -> bool:
    mid = (int(p["start"]) + int(p["stop"])) // 2
    return bool(np.any((takes["start"] <= mid) & (mid < takes["stop"])))


def virtual_streams(recipe: str | os.PathLike | None = None, ranges: StrikeRanges | None = None,
                    reps: int | None = None) -> list[GestureStream]:
    """The players of a sample recipe (default: the embedded sample's), as ``touche sample`` makes them."""
    rec = load_recipe(recipe)
    return [player_stream(rec, p, ranges=ranges, **({"reps": int(reps)} if reps else {})) for p in rec["players"]]


@dataclass(frozen=True)
class Agreement:
    """The segmenter against a stream's own (button) segments."""

    takes: int  # button segments
    found: int  # ... overlapped by a proposed segment
    same_class: int  # ... whose class is the take's
    proposed: int  # proposed segments
    unmatched: int  # ... overlapping no take (wind-ups, recoveries, idle)


def agreement(stream: GestureStream) -> Agreement:
    truth, prop = stream.segments, find_strikes(stream)
    found = same = 0
    for t in truth:
        overlap = np.minimum(prop["stop"], t["stop"]) - np.maximum(prop["start"], t["start"])
        k = int(np.argmax(overlap)) if len(prop) else -1
        if k >= 0 and overlap[k] > 0:
            found += 1
            same += int(prop["label"][k] == t["label"])
    hit_any = np.array([np.any(np.minimum(truth["stop"], p["stop"]) > np.maximum(truth["start"], p["start"])) for p in prop], bool)
    return Agreement(len(truth), found, same, len(prop), int(np.sum(~hit_any)) if len(prop) else 0)
