"""Evaluation of a gesture recogniser: the paper's Figure 3, a confusion matrix, events.

Predictions come from the numpy runtime (``touche.runtime.recognizer``), the code a game runs,
so what is measured is what ships. ``report.json`` holds these top-level keys:

- ``frame_accuracy``: class accuracy over all scored frames ("none" included);
- ``none_kept``: the share of scored "none" frames (no strike) predicted "none";
- ``mid_accuracy``: over gesture frames at 25-75 % true progress;
- ``accuracy_by_progress``: class accuracy of gesture frames in 10 bins of true progress;
- ``progress_mae``: mean absolute progress error over gesture frames;
- ``progress_envelopes``: per bin of true progress, the mean prediction and the absolute errors
  that 50 % and 95 % of predictions stay within (Figure 3's envelopes);
- ``confusion``: counts, rows the true class, columns the predicted one, over the 9 classes;
- ``events``: the paper's events (begin under 50 % progress, end over 50 %): ``precision``,
  ``recall``, ``f1`` (a begin matches a true segment of its class that it falls inside, each
  segment at most once), ``median_latency_ms`` (true onset to begin), ``false_per_minute``
  (begins inside no segment of their class, per minute of stream), ``before_half`` (matched
  begins that came before 50 % of their strike's true progress) and ``recall_before_half``
  (their share of the segments: strikes announced in time), ``median_progress_at_begin``;
- added: ``data`` (what was evaluated), ``model`` (which run), ``by_stream`` (frame figures of
  each stream, with its player's height and handedness), ``compare`` (the same figures of
  other runs on the same streams, e.g. a model trained without augmentation).

Frames inside segments flagged BAD / REDO / INCOMPLETE are not scored; begins inside them are
not counted.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from touche import ToucheError
from touche.data import CLASSES, N_CLASSES, Dataset
from touche.runtime.bundle import read_json, write_json
from touche.runtime.recognizer import GestureEvent, GestureRecognizer
from trainers.gesture.config import GestureConfig
from trainers.gesture.data import StreamData, dataset_splits, prepare_stream
from trainers.rundir import finite

N_BINS = 10
MID = (0.25, 0.75)
EARLY_S = 0.15
HEADLINE = ("frame_accuracy", "none_kept", "mid_accuracy", "accuracy_by_progress", "progress_mae", "progress_envelopes", "confusion", "events")


def _safe(num: float, den: float) -> float:
    return float(num / den) if den else float("nan")


def progress_bins(p: np.ndarray) -> np.ndarray:
    return np.minimum((np.asarray(p) * N_BINS).astype(int), N_BINS - 1)


def frame_metrics(items: list[tuple[StreamData, np.ndarray, np.ndarray]]) -> dict[str, Any]:
    """Frame-level figures over (stream, probs (T, 9), progress (T,)) items."""
    ys, ps, preds, progs = [], [], [], []
    for s, probs, prog in items:
        ys.append(s.y)
        ps.append(s.p)
        preds.append(np.argmax(probs, axis=1))
        progs.append(np.asarray(prog))
    y, p, pred, prog = (np.concatenate(a) if a else np.zeros(0) for a in (ys, ps, preds, progs))
    y = y.astype(np.int64)
    pred = pred.astype(np.int64)
    scored = y >= 0
    gesture = y > 0
    mid = gesture & (p >= MID[0]) & (p <= MID[1])
    bins = progress_bins(p)
    edges = np.linspace(0, 1, N_BINS + 1)
    acc_bins, n_bins, pred_mean, err50, err95, true_mean = [], [], [], [], [], []
    err = np.abs(prog - p)
    for b in range(N_BINS):
        m = gesture & (bins == b)
        n_bins.append(int(m.sum()))
        acc_bins.append(_safe(np.sum(pred[m] == y[m]), m.sum()))
        true_mean.append(float(p[m].mean()) if m.any() else float("nan"))
        pred_mean.append(float(prog[m].mean()) if m.any() else float("nan"))
        err50.append(float(np.quantile(err[m], 0.5)) if m.any() else float("nan"))
        err95.append(float(np.quantile(err[m], 0.95)) if m.any() else float("nan"))
    confusion = np.zeros((N_CLASSES, N_CLASSES), dtype=np.int64)
    np.add.at(confusion, (y[scored], pred[scored]), 1)
    bin_pairs = [[float(edges[i]), float(edges[i + 1])] for i in range(N_BINS)]
    none = y == 0
    return {
        "frame_accuracy": _safe(np.sum(pred[scored] == y[scored]), scored.sum()),
        "none_kept": _safe(np.sum(pred[none] == 0), none.sum()),
        "mid_accuracy": _safe(np.sum(pred[mid] == y[mid]), mid.sum()),
        "accuracy_by_progress": {"bins": bin_pairs, "accuracy": acc_bins, "frames": n_bins},
        "progress_mae": float(err[gesture].mean()) if gesture.any() else float("nan"),
        "progress_envelopes": {
            "bins": bin_pairs,
            "true_mean": true_mean,
            "pred_mean": pred_mean,
            "abs_error_50": err50,
            "abs_error_95": err95,
        },
        "confusion": {"classes": list(CLASSES), "rows": "true", "columns": "predicted", "matrix": confusion.tolist()},
    }


def event_metrics(items: list[tuple[StreamData, list[GestureEvent]]]) -> dict[str, Any]:
    """The paper's begin events scored against the true segments."""
    n_begin = tp = false = early = duplicates = n_seg = ends = ends_complete = 0
    latencies: list[float] = []
    begin_progress: list[float] = []
    end_progress: list[float] = []
    minutes = 0.0
    for s, events in items:
        minutes += len(s.y) / s.fps / 60.0
        seg = s.segments
        n_seg += len(seg)
        matched = np.zeros(len(seg), dtype=bool)
        starts, stops = seg["start"].astype(np.int64), seg["stop"].astype(np.int64)
        for ev in events:
            if ev.kind == "end":
                ends += 1
                ends_complete += int(ev.complete)
                if ev.complete:
                    i = np.flatnonzero((starts <= ev.frame) & (ev.frame < stops))
                    if i.size:
                        end_progress.append(float(s.p[ev.frame]))
                continue
            if ev.frame < len(s.skipped) and s.skipped[ev.frame]:
                continue  # inside a skipped (BAD / REDO / INCOMPLETE) segment
            n_begin += 1
            i = np.flatnonzero((starts <= ev.frame) & (ev.frame < stops) & (seg["label"].astype(int) == ev.label))
            if not i.size:
                false += 1
                ahead = (starts - ev.frame > 0) & (starts - ev.frame <= EARLY_S * s.fps) & (seg["label"].astype(int) == ev.label)
                early += int(ahead.any())
            elif matched[i[0]]:
                duplicates += 1
            else:
                matched[i[0]] = True
                tp += 1
                latencies.append(float(s.t[ev.frame] - s.t[starts[i[0]]]) * 1000.0)
                begin_progress.append(float(s.p[ev.frame]))
    precision, recall = _safe(tp, n_begin), _safe(tp, n_seg)
    f1 = _safe(2 * precision * recall, precision + recall) if n_begin and n_seg else float("nan")
    return {
        "precision": precision,
        "recall": recall,
        "f1": f1,
        "median_latency_ms": float(np.median(latencies)) if latencies else float("nan"),
        "false_per_minute": _safe(false, minutes),
        "begins": n_begin,
        "segments": n_seg,
        "matched": tp,
        "duplicates": duplicates,
        "false": false,
        "false_early": early,  # of the false: begins up to EARLY_S before the onset of their class
        "before_half": int(np.sum(np.array(begin_progress) < 0.5)),
        "recall_before_half": _safe(int(np.sum(np.array(begin_progress) < 0.5)), n_seg),
        "median_progress_at_begin": float(np.median(begin_progress)) if begin_progress else float("nan"),
        "ends": ends,
        "ends_complete": ends_complete,
        "median_true_progress_at_end": float(np.median(end_progress)) if end_progress else float("nan"),
        "minutes": minutes,
    }


def run_metrics(recognizer: GestureRecognizer, streams: list[StreamData], raw) -> dict[str, Any]:
    """All headline figures of one recogniser over prepared streams (``raw``: their GestureStreams)."""
    frames, events = [], []
    for s, stream in zip(streams, raw):
        recognizer.reset()
        out = recognizer.run(stream)
        frames.append((s, out["probs"], out["progress"]))
        events.append((s, out["events"]))
    by_stream = []
    for item, stream in zip(frames, raw):
        fm = frame_metrics([item])
        by_stream.append({
            "name": stream.name, "subject": stream.subject, "height_m": stream.height_m,
            "handedness": stream.handedness, "augmented_from": stream.augmented_from,
            **{k: fm[k] for k in ("frame_accuracy", "none_kept", "mid_accuracy", "progress_mae")},
        })
    return {**frame_metrics(frames), "events": event_metrics(events), "by_stream": by_stream}


def resolve_split(run_dir: str | os.PathLike, data: str | os.PathLike, split: str) -> str:
    """``auto``: the test split of the file the run trained on, every stream of any other file."""
    if split != "auto":
        return split
    cfg_path = Path(run_dir) / "config.json"
    trained_on = read_json(cfg_path).get("data") if cfg_path.exists() else None
    return "test" if trained_on and Path(trained_on).resolve() == Path(data).resolve() else "all"


def load_eval_streams(data: str | os.PathLike, split: str, cfg: GestureConfig, seed: int = 0):
    with Dataset.open(data, kind="gestures") as ds:
        if split == "all":
            names = ds.names()
        else:
            splits = dataset_splits(ds, cfg.splits, seed=seed)
            if split not in splits:
                raise ToucheError(f"{data}: no split {split!r} (choose one of {', '.join([*splits, 'all'])})")
            names = splits[split]
        if not names:
            raise ToucheError(f"{data}: split {split!r} holds no streams")
        raw = [ds.read_stream(n) for n in names]
    return raw


def evaluate_run(
    run_dir: str | os.PathLike,
    data: str | os.PathLike,
    *,
    split: str = "auto",
    compare: dict[str, str | os.PathLike] | None = None,
) -> dict[str, Any]:
    """The report of ``run_dir``'s recogniser on ``data`` (and of ``compare`` runs, same streams)."""
    recognizer = GestureRecognizer.load(run_dir)
    cfg = GestureConfig.from_dict(recognizer.meta["config"])
    split = resolve_split(run_dir, data, split)
    raw = load_eval_streams(data, split, cfg, seed=cfg.seed)
    streams = [prepare_stream(s, cfg) for s in raw]
    report = run_metrics(recognizer, streams, raw)
    report["data"] = {
        "file": str(Path(data).resolve()),
        "split": split,
        "streams": [s.name for s in raw],
        "frames": int(sum(len(s.y) for s in streams)),
        "minutes": round(sum(len(s.y) / s.fps for s in streams) / 60.0, 3),
        "segments": int(sum(len(s.segments) for s in streams)),
        "subjects": sorted({r.subject for r in raw}),
        "heights_m": sorted({round(r.height_m, 3) for r in raw}),
    }
    report["model"] = _model_info(run_dir, recognizer)
    report["compare"] = {}
    for label, other in (compare or {}).items():
        rec = GestureRecognizer.load(other)
        ocfg = GestureConfig.from_dict(rec.meta["config"])
        if ocfg.skip_flags != cfg.skip_flags:
            streams_o = [prepare_stream(s, ocfg) for s in raw]
        else:
            streams_o = streams
        report["compare"][label] = {**run_metrics(rec, streams_o, raw), "model": _model_info(other, rec)}
    return report


def _model_info(run_dir, recognizer: GestureRecognizer) -> dict[str, Any]:
    meta = recognizer.meta
    training = meta.get("training", {})
    return {
        "run": str(Path(run_dir).resolve()),
        "preset": meta.get("config", {}).get("preset"),
        "trained_on": training.get("data"),
        "train_frames": training.get("train_frames"),
        "steps": training.get("steps"),
        "train_seconds": training.get("seconds"),
        "receptive_field": meta.get("architecture", {}).get("receptive_field"),
    }


def write_report(report: dict[str, Any], path: str | os.PathLike) -> None:
    write_json(path, finite(report))
