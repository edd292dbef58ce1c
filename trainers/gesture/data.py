"""The recogniser's data: prepared streams, their splits, class weights and training windows.

Frames of skipped segments (BAD / REDO / INCOMPLETE) get the target ``IGNORE`` and count for
neither loss nor any metric; the first frames of a window that lack their receptive field of
context are not scored either. No torch here: the window sampler returns numpy arrays.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from touche import ToucheError
from touche.data import N_CLASSES, Dataset, GestureStream
from touche.features.gesture import IGNORE, N_FEATURES, frame_targets, kept_segments, stream_features
from trainers.gesture.config import GestureConfig


@dataclass
class StreamData:
    """One stream ready for training: features and targets, frame axis first."""

    name: str
    x: np.ndarray  # (T, 14) float32 raw features
    y: np.ndarray  # (T,) int64 class, IGNORE where skipped
    p: np.ndarray  # (T,) float32 true progress
    segments: np.ndarray  # kept (not skipped) segments
    t: np.ndarray  # (T,) seconds
    fps: float
    skipped: np.ndarray  # (T,) bool: inside a skipped segment


def prepare_stream(stream: GestureStream, cfg: GestureConfig) -> StreamData:
    y, p = frame_targets(stream, cfg.skip_flags)
    return StreamData(
        stream.name, stream_features(stream, cfg.features), y, p, kept_segments(stream, cfg.skip_flags),
        stream.t, stream.fps, y == IGNORE,
    )


def dataset_splits(ds: Dataset, fractions: dict[str, float], seed: int = 0) -> dict[str, list[str]]:
    """The file's splits, or (none stored) ``Dataset.make_splits``' rule without writing."""
    stored = ds.splits()
    if stored.get("train"):
        return stored
    return ds.propose_splits(fractions, seed=seed)


def load_split_streams(path: str | os.PathLike, cfg: GestureConfig) -> dict[str, list[StreamData]]:
    """Prepared train / val / test streams of a gestures file."""
    with Dataset.open(path, kind="gestures") as ds:
        splits = dataset_splits(ds, cfg.splits, seed=cfg.seed)
        out: dict[str, list[StreamData]] = {}
        for split in ("train", "val", "test"):
            streams = (ds.read_stream(n) for n in splits.get(split, []))
            # a stream a curator marked bad as a whole (labeler: attribute flags = ["bad"]) is skipped
            out[split] = [prepare_stream(s, cfg) for s in streams if "bad" not in (s.attrs.get("flags") or [])]
    if not out["train"]:
        raise ToucheError(f"{path}: no training streams (the train split is empty)")
    return out


def class_weights(streams: list[StreamData], mode: str) -> np.ndarray:
    counts = np.bincount(np.concatenate([s.y[s.y >= 0] for s in streams]), minlength=N_CLASSES).astype(np.float64)
    if mode == "none":
        return np.ones(N_CLASSES)
    if mode not in ("inverse", "sqrt"):
        raise ToucheError(f"class_balance must be inverse, sqrt or none, not {mode!r}")
    freq = np.maximum(counts, 1.0) / max(counts.sum(), 1.0)
    w = 1.0 / freq if mode == "inverse" else 1.0 / np.sqrt(freq)
    w[counts == 0] = 0.0
    return w / np.sum(w * freq)  # mean weight over frames = 1


class WindowSampler:
    """Random training windows; batch ``step`` depends only on (seed, step), so resume repeats it."""

    def __init__(self, streams: list[StreamData], cfg: GestureConfig) -> None:
        self.streams = streams
        self.cfg = cfg
        lengths = np.array([len(s.y) for s in streams], dtype=np.float64)
        self.prob = lengths / lengths.sum()

    def __call__(self, step: int, rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(x (R, W, 14) float32, y (R, W) int64, progress (R, W) float32, gesture frames (R, W) bool).

        ``rows``: which rows of the step's global batch to fill (one rank's shard; default all B).
        Every window is drawn, filled or not, so a row holds the same window in any shard.
        """
        cfg = self.cfg
        rng = np.random.default_rng([cfg.seed, step])
        W, B = cfg.window, cfg.batch_size
        rows = np.arange(B) if rows is None else np.asarray(rows)
        slot = {int(b): r for r, b in enumerate(rows)}
        x = np.zeros((len(rows), W, N_FEATURES), dtype=np.float32)
        y = np.full((len(rows), W), IGNORE, dtype=np.int64)
        p = np.zeros((len(rows), W), dtype=np.float32)
        for b, si in enumerate(rng.choice(len(self.streams), size=B, p=self.prob)):
            s = self.streams[si]
            n = len(s.y)
            start = int(rng.integers(0, max(n - W, 0) + 1))
            if b not in slot:
                continue
            r = slot[b]
            stop = min(start + W, n)
            m = stop - start
            x[r, :m], y[r, :m], p[r, :m] = s.x[start:stop], s.y[start:stop], s.p[start:stop]
            if m < W:  # repeat the last pose: padding stays plausible input, and is not scored
                x[r, m:] = s.x[stop - 1]
            if start > 0:  # no full receptive field here: do not score
                y[r, : cfg.receptive_field - 1] = IGNORE
        return x, y, p, y > 0
