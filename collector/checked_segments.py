"""A curator's checked strike segments of converted mocap, kept as a small JSON file.

``touche mocap-to-stream --segment auto`` proposes strikes (flagged ``PROPOSED``); a curator
checks them by eye and keeps the result here, so that the same conversion of the same
third-party files gives the checked streams again without shipping the files
(``touche mocap-to-stream ... --segments FILE.json``). The format (``datasets/SCHEMA.md``)::

    {"description": "...", "fps": 90,
     "streams": {"002_07": {"frames": 1688,
                            "strikes": [[97, 149, "down"], ...],
                            "rejected": [[168, 229, "up", "why it is no strike"], ...]}}}

``strikes`` are ``[start, stop, class]`` (frames of the converted stream, ``stop``
exclusive); ``rejected`` records the proposals the curator threw out and why (documentation
only). ``frames`` guards against applying the file to another conversion.

The bounds are the segmenter's cut, the fast part of a strike (from 30 % of the tip's peak
speed). A collector's button is held for more of it: the virtual player presses it as the
strike starts and lets go as it ends. ``bounds="button"`` widens each strike by
``BUTTON_LEAD`` of its length before and ``BUTTON_LAG`` after (never over a neighbour), so
that real strikes are labelled as the recogniser's training data are. On the virtual players
the segmenter's cut runs from 0.12 to 0.78 of the button press (medians over 227
and 308 takes of the held-out and sample recipes; the player presses as its blade turns into
the cut); ``tests/collector/test_checked_segments.py`` measures it again.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from touche import ToucheError
from touche.data import CLASSES, GestureStream
from touche.data.gestures import make_segments

MAX_BYTES = 1 << 20  # a checked-segments file is small; refuse anything larger before reading it
BUTTON_LEAD = 0.18  # a press starts this share of the segmenter's cut before it (0.121 / 0.659) ...
BUTTON_LAG = 0.33  # ... and ends this share after it (0.220 / 0.659)
BOUNDS = ("checked", "button")


class CheckedSegmentsError(ToucheError):
    """A checked-segments file that cannot be used (the file and the problem in one line)."""


@dataclass(frozen=True)
class CheckedStream:
    frames: int
    strikes: tuple[tuple[int, int, int], ...]  # (start, stop, class index)


def read_checked(path: str | os.PathLike) -> dict[str, CheckedStream]:
    """The checked streams of a file, by stream name."""
    path = Path(path)
    try:
        if path.stat().st_size > MAX_BYTES:
            raise CheckedSegmentsError(f"{path}: larger than {MAX_BYTES} bytes; not a checked-segments file")
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CheckedSegmentsError(f"{path}: no such file") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise CheckedSegmentsError(f"{path}: not valid JSON ({e})") from None
    streams = data.get("streams") if isinstance(data, dict) else None
    if not isinstance(streams, dict) or not streams:
        raise CheckedSegmentsError(f"{path}: needs a non-empty \"streams\" table")
    return {str(name): _stream(path, str(name), entry) for name, entry in streams.items()}


def _stream(path: Path, name: str, entry) -> CheckedStream:
    where = f"{path}: stream {name!r}"
    if not isinstance(entry, dict) or not isinstance(entry.get("frames"), int) or entry["frames"] < 1:
        raise CheckedSegmentsError(f"{where} needs \"frames\", a positive integer")
    rows = entry.get("strikes")
    if not isinstance(rows, list):
        raise CheckedSegmentsError(f"{where} needs a \"strikes\" list")
    strikes, last = [], 0
    for i, row in enumerate(rows):
        ok = isinstance(row, list) and len(row) == 3 and all(isinstance(v, int) and not isinstance(v, bool) for v in row[:2])
        if not ok or row[2] not in CLASSES[1:]:
            raise CheckedSegmentsError(f"{where}: strike {i} must be [start, stop, class] with a class of {', '.join(CLASSES[1:])}, not {row!r}")
        start, stop = row[0], row[1]
        if not last <= start < stop <= entry["frames"]:
            raise CheckedSegmentsError(f"{where}: strike {i} [{start}, {stop}) overlaps the one before, is empty or ends past frame {entry['frames']}")
        strikes.append((start, stop, CLASSES.index(row[2])))
        last = stop
    return CheckedStream(int(entry["frames"]), tuple(strikes))


def button_bounds(strikes: tuple[tuple[int, int, int], ...], n_frames: int) -> list[tuple[int, int, int]]:
    """``strikes`` (start, stop, class) widened to what a button press spans: ``BUTTON_LEAD``
    and ``BUTTON_LAG`` of each one's length, within the stream, each side at most to halfway
    to its neighbour."""
    order = sorted(strikes)
    out = []
    for i, (a, b, k) in enumerate(order):
        lo = 0 if i == 0 else (order[i - 1][1] + a + 1) // 2
        hi = n_frames if i == len(order) - 1 else (b + order[i + 1][0]) // 2
        n = b - a
        out.append((max(lo, min(a, a - round(BUTTON_LEAD * n))), min(hi, max(b, b + round(BUTTON_LAG * n))), k))
    return out


def apply_checked(stream: GestureStream, checked: dict[str, CheckedStream], source: str | os.PathLike = "",
                  bounds: str = "checked") -> GestureStream:
    """``stream`` with its checked strikes (no flags: a curator has checked them), their
    bounds as checked or widened to a button press's (``button_bounds``); a stream the file
    does not name, or one of another length than the file's, is refused."""
    if bounds not in BOUNDS:
        raise ValueError(f"bounds must be one of {', '.join(BOUNDS)}, not {bounds!r}")
    entry = checked.get(stream.name)
    if entry is None:
        raise CheckedSegmentsError(f"{source}: has no checked segments for stream {stream.name!r} (it names {', '.join(checked)})")
    if entry.frames != stream.n_frames:
        raise CheckedSegmentsError(f"{source}: stream {stream.name!r} has {stream.n_frames} frames here, the checked segments "
                                   f"were made on {entry.frames} (another conversion?)")
    strikes = button_bounds(entry.strikes, stream.n_frames) if bounds == "button" else entry.strikes
    return stream.with_segments(make_segments([(a, b, k, 0, 0) for a, b, k in strikes]))
