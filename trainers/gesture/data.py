"""The recogniser's data: prepared streams, their splits, class weights and training windows.

Frames of skipped segments (BAD / REDO / INCOMPLETE) get the target ``IGNORE`` and count for
neither loss nor any metric; the first frames of a window that lack their receptive field of
context are not scored either. No torch here: the window sampler returns numpy arrays.

:func:`training_batch` turns the sampler's windows into what the loss sees: a share of them
mirrored left <-> right with their classes (``mirror``), a share without the controllers'
orientation (``orientation_dropout``: those features set to 0), and per-frame weights
(:func:`frame_weights`) that reward early correct frames (``early_weight``) and punish a class
called just before a strike's onset (``onset_guard_*``), where a begin event is a false one.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from touche import ToucheError
from touche.data import N_CLASSES, Dataset, GestureStream
from touche.features.gesture import (
    FEATURE_NAMES,
    IGNORE,
    MIRRORED_CLASS,
    N_FEATURES,
    RATE_NAMES,
    frame_targets,
    kept_segments,
    mirror_features,
    stream_features,
)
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
        """(x (R, W, F) float32, y (R, W) int64, progress (R, W) float32, gesture frames (R, W) bool).

        ``rows``: which rows of the step's global batch to fill (one rank's shard; default all B).
        Every window is drawn, filled or not, so a row holds the same window in any shard.
        """
        cfg = self.cfg
        rng = np.random.default_rng([cfg.seed, step])
        W, B = cfg.window, cfg.batch_size
        rows = np.arange(B) if rows is None else np.asarray(rows)
        slot = {int(b): r for r, b in enumerate(rows)}
        x = np.zeros((len(rows), W, cfg.features.n_features), dtype=np.float32)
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
            if m < W:  # repeat the last pose, still: padding stays plausible input, and is not scored
                x[r, m:] = s.x[stop - 1]
                x[r, m:, N_FEATURES:] = 0.0  # the rates, where the features have them
            if start > 0:  # no full receptive field here: do not score
                y[r, : cfg.receptive_field - 1] = IGNORE
        return x, y, p, y > 0


MIRROR_DRAW = 1  # the mirror's generator: (seed, step, MIRROR_DRAW), apart from the sampler's
ORIENTATION_DRAW = 2  # likewise, the windows whose orientation features are dropped


def orientation_columns(n_features: int) -> np.ndarray:
    """The columns of the controllers' orientation (quaternions, and their rates when the
    features have them) in features of ``n_features`` columns."""
    return np.array([i for i in range(n_features) if ".q" in (FEATURE_NAMES + RATE_NAMES)[i]], dtype=np.int64)


def normalizer_frames(streams: list[StreamData], cfg: GestureConfig) -> list[np.ndarray]:
    """The frames the normalisation is fitted on: the training features, and their mirror
    images when windows are mirrored (so that both sides normalise alike)."""
    frames = [s.x for s in streams]
    return frames + [mirror_features(x) for x in frames] if cfg.mirror > 0 else frames


def frame_weights(y: np.ndarray, p: np.ndarray, cfg: GestureConfig) -> np.ndarray:
    """(B, W) float32 weights of the frames of windows with classes ``y`` and progress ``p``.

    A strike's frames weigh ``1 + early_weight * (1 - p / early_span)`` up to ``early_span``
    of its progress, 1 after; "none" frames up to ``guard_s`` before an onset (a strike's first
    frame: class > 0, progress 0) or after an end (its last: progress 1) weigh
    ``1 + guard_weight``; all others 1.
    """
    y, p = np.asarray(y), np.asarray(p, dtype=np.float32)
    w = np.ones(y.shape, dtype=np.float32)
    gesture = y > 0
    if cfg.early_weight > 0:
        w += np.where(gesture, cfg.early_weight * np.clip(1.0 - p / cfg.early_span, 0.0, 1.0), 0.0).astype(np.float32)
    guard = int(round(cfg.guard_s * cfg.fps))
    if cfg.guard_weight > 0 and guard > 0:
        near = _within(gesture & (p == 0.0), guard, ahead=True) | _within(gesture & (p == 1.0), guard, ahead=False)
        w += np.where((y == 0) & near, cfg.guard_weight, 0.0).astype(np.float32)
    return w


def _within(marks: np.ndarray, frames: int, *, ahead: bool) -> np.ndarray:
    """(B, W) bool: a mark in the next ``frames`` frames (``ahead``) or the last ``frames``."""
    m = marks[:, ::-1] if not ahead else marks
    count = np.cumsum(m[:, ::-1].astype(np.int64), axis=1)[:, ::-1]  # marks at or after each frame
    later = np.concatenate([count[:, frames + 1 :], np.zeros((m.shape[0], frames + 1), np.int64)], axis=1)
    out = (count - m) > later
    return out[:, ::-1] if not ahead else out


def _windows_drawn(cfg: GestureConfig, step: int, rows: np.ndarray | None, n: int, which: int, share: float) -> np.ndarray:
    """(n,) bool: which of these windows a share-``share`` draw of ``step`` picks. The draw is
    over the step's whole batch (generator (seed, step, ``which``)), so that a window of a
    shard (``rows``) is picked as it is in the whole batch."""
    draw = np.random.default_rng([cfg.seed, step, which]).random(n if rows is None else cfg.batch_size)
    return (draw if rows is None else draw[np.asarray(rows)]) < share


def training_batch(batch: tuple[np.ndarray, ...], step: int, cfg: GestureConfig,
                   rows: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
    """The sampler's (x, y, p, gesture) for ``step`` with a share of windows mirrored, and
    the frame weights appended: (x, y, p, gesture, weights). Depends only on (seed, step).

    ``rows``: which rows of the step's global batch of ``batch_size`` these are (one rank's
    shard, as the sampler's); a row is mirrored or not alike in any shard."""
    x, y, p, gesture = batch
    if cfg.mirror > 0:
        flip = _windows_drawn(cfg, step, rows, len(x), MIRROR_DRAW, cfg.mirror)
        x = x.copy()
        x[flip] = mirror_features(x[flip])
        y = np.where(flip[:, None] & (y > 0), MIRRORED_CLASS[np.maximum(y, 0)], y)
    if cfg.orientation_dropout > 0:
        drop = np.flatnonzero(_windows_drawn(cfg, step, rows, len(x), ORIENTATION_DRAW, cfg.orientation_dropout))
        x = x.copy()
        x[np.ix_(drop, np.arange(x.shape[1]), orientation_columns(x.shape[2]))] = 0.0
    return x, y, p, gesture, frame_weights(y, p, cfg)
