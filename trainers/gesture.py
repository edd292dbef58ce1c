"""The gesture recogniser: the paper's causal 1-D convolution, its config, data and training.

One dataclass (:class:`GestureConfig`) holds everything: architecture, features, training. It
is saved with every checkpoint (``checkpoint.json``) and in the bundle (``gesture.json``).

Network (defaults = the paper): raw features (B, T, 14) are normalised inside the model, then
two causal convolutions of 100 channels, kernel 4, the first dilated by 4 (receptive field
1 + 3*4 + 3*1 = 16 frames), ReLU and dropout 0.5 after each, then two heads per frame: 9 class
logits ("none" + 8 directions) and progress (sigmoid, in [0, 1]). Sequence to sequence: any T.

Training: random windows of the training streams (the paper: 175 windows of 2000 frames),
Adam, cross entropy with class weights (balance), progress loss (squared error) on gesture
frames only; frames of skipped segments (BAD / REDO / INCOMPLETE) count for neither loss, and
the first frames of a window that lack their 16-frame context are not scored either.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from scipy.spatial.transform import Rotation
from torch import nn

from touche import ToucheError
from touche.data import CLASSES, N_CLASSES, Dataset, GestureStream
from touche.data.schema import CLASS_DIRECTIONS
from touche.features.gesture import (
    DEFAULT_SKIP_FLAGS,
    IGNORE,
    N_FEATURES,
    FeatureNormalizer,
    FeatureSpec,
    frame_targets,
    kept_segments,
    stream_features,
)
from touche.runtime.bundle import save_model, write_json
from touche.runtime.recognizer import MODEL_NAME, EventConfig
from trainers.loop import RunDir, train_loop


@dataclass
class GestureConfig:
    # architecture (the paper's network)
    channels: int = 100
    kernel_size: int = 4
    dilations: tuple[int, ...] = (4, 1)
    dropout: float = 0.5
    n_classes: int = N_CLASSES
    # features
    fps: float = 90.0
    head_time_constant_s: float = 0.5
    # training
    preset: str = "quick"
    steps: int = 800
    batch_size: int = 16
    window: int = 256
    lr: float = 3e-3
    lr_min_frac: float = 0.1  # cosine decay to this fraction of lr
    weight_decay: float = 0.0
    progress_weight: float = 2.0
    class_balance: str = "sqrt"  # "inverse", "sqrt" or "none": class weights from train frequencies
    skip_flags: int = DEFAULT_SKIP_FLAGS
    grad_clip: float = 1.0
    seed: int = 0
    eval_every: int = 100
    checkpoint_every: int = 200
    threads: int = 1
    tune_events: bool = True  # choose the event debounce / confidence on the validation split
    splits: dict[str, float] = field(default_factory=lambda: {"train": 0.7, "val": 0.15, "test": 0.15})

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value, default = getattr(self, f.name), f.default if f.default is not dataclasses.MISSING else None
            kind = type(default) if default is not None else dict
            ok = isinstance(value, kind) or (kind is float and isinstance(value, int) and not isinstance(value, bool))
            if kind is int and isinstance(value, bool):
                ok = False
            if kind is tuple and isinstance(value, list):
                value, ok = tuple(value), True
            if not ok:
                raise ToucheError(f"gesture config {f.name} must be {kind.__name__}, not {value!r}")
            setattr(self, f.name, float(value) if kind is float else value)
        if not all(isinstance(d, int) and d >= 1 for d in self.dilations) or not self.dilations:
            raise ToucheError(f"gesture config dilations must be positive integers, not {self.dilations!r}")
        for name in ("channels", "kernel_size", "steps", "batch_size", "window", "threads", "eval_every", "checkpoint_every"):
            if getattr(self, name) < 1:
                raise ToucheError(f"gesture config {name} must be at least 1, not {getattr(self, name)}")
        if not 0.0 <= self.dropout < 1.0:
            raise ToucheError(f"gesture config dropout must be in [0, 1), not {self.dropout}")

    @property
    def receptive_field(self) -> int:
        return 1 + sum((self.kernel_size - 1) * d for d in self.dilations)

    @property
    def features(self) -> FeatureSpec:
        return FeatureSpec(fps=self.fps, head_time_constant_s=self.head_time_constant_s)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["dilations"] = list(self.dilations)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> GestureConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ToucheError(f"unknown gesture config keys: {', '.join(unknown)}")
        d = dict(d)
        if "dilations" in d:
            d["dilations"] = tuple(int(v) for v in d["dilations"])
        return cls(**d)


PRESETS: dict[str, dict[str, Any]] = {
    # reaches the quality on the embedded sample (x6 augmented) in minutes on 2 cores
    # (one thread: on a shared 2-core machine two torch threads contend and run ~5x slower)
    "quick": {"preset": "quick", "steps": 800, "batch_size": 16, "window": 256, "lr": 3e-3, "eval_every": 100, "threads": 1},
    # the paper: batches of 175 sequences of 2000 frames, 6200 epochs (~one batch per epoch
    # on the paper's 7x augmented 11 minutes)
    "paper": {"preset": "paper", "steps": 6200, "batch_size": 175, "window": 2000, "lr": 1e-3, "eval_every": 200, "checkpoint_every": 100},
    # a few steps on tiny data (tests, CI)
    "smoke": {"preset": "smoke", "steps": 6, "batch_size": 4, "window": 96, "eval_every": 3, "checkpoint_every": 3, "threads": 1},
}


def preset_config(name: str, **overrides: Any) -> GestureConfig:
    if name not in PRESETS:
        raise ToucheError(f"unknown preset {name!r}; presets are {', '.join(PRESETS)}")
    return GestureConfig.from_dict({**PRESETS[name], **overrides})


# --- the model ----------------------------------------------------------------------------
class GestureNet(nn.Module):
    """(B, T, 14) raw features -> class logits (B, T, 9), progress (B, T) in [0, 1]."""

    def __init__(self, cfg: GestureConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.register_buffer("feature_mean", torch.zeros(N_FEATURES))
        self.register_buffer("feature_std", torch.ones(N_FEATURES))
        c_in = N_FEATURES
        convs = []
        for d in cfg.dilations:
            convs.append(nn.Conv1d(c_in, cfg.channels, cfg.kernel_size, dilation=d))
            c_in = cfg.channels
        self.convs = nn.ModuleList(convs)
        self.pads = [(cfg.kernel_size - 1) * d for d in cfg.dilations]
        self.drop = nn.Dropout(cfg.dropout)
        self.class_head = nn.Linear(c_in, cfg.n_classes)
        self.progress_head = nn.Linear(c_in, 1)

    def set_normalizer(self, norm: FeatureNormalizer) -> None:
        self.feature_mean.copy_(torch.as_tensor(norm.mean, dtype=torch.float32))
        self.feature_std.copy_(torch.as_tensor(norm.std, dtype=torch.float32))

    def normalizer(self) -> FeatureNormalizer:
        return FeatureNormalizer(self.feature_mean.double().numpy().copy(), self.feature_std.double().numpy().copy())

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = ((x - self.feature_mean) / self.feature_std).transpose(1, 2)  # (B, F, T)
        for conv, pad in zip(self.convs, self.pads):
            h = self.drop(F.relu(conv(F.pad(h, (pad, 0)))))  # causal: pad the past only
        h = h.transpose(1, 2)  # (B, T, C)
        return self.class_head(h), torch.sigmoid(self.progress_head(h)).squeeze(-1)


def bundle_tensors(model: GestureNet) -> dict[str, np.ndarray]:
    return {k: v.detach().cpu().numpy().astype(np.float32) for k, v in model.state_dict().items()}


def bundle_meta(model: GestureNet, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    cfg = model.cfg
    return {
        "model": "gesture-conv1d",
        "architecture": {
            "in_features": N_FEATURES,
            "channels": cfg.channels,
            "kernel_size": cfg.kernel_size,
            "dilations": list(cfg.dilations),
            "n_classes": cfg.n_classes,
            "receptive_field": cfg.receptive_field,
            "outputs": {"logits": "per-frame class logits (softmax = probabilities)", "progress": "sigmoid, 0..1"},
        },
        "classes": list(CLASSES),
        "fps": cfg.fps,
        "features": cfg.features.to_dict(),
        "normalization": model.normalizer().to_dict(),
        "events": asdict(EventConfig()),
        "config": cfg.to_dict(),
        **(extra or {}),
    }


def model_from_bundle(tensors: dict[str, np.ndarray], meta: dict[str, Any]) -> GestureNet:
    model = GestureNet(GestureConfig.from_dict(meta["config"]))
    model.load_state_dict({k: torch.from_numpy(np.asarray(v)) for k, v in tensors.items()})
    return model.eval()


# --- data ---------------------------------------------------------------------------------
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

    def __call__(self, step: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        cfg = self.cfg
        rng = np.random.default_rng([cfg.seed, step])
        W, B = cfg.window, cfg.batch_size
        x = np.zeros((B, W, N_FEATURES), dtype=np.float32)
        y = np.full((B, W), IGNORE, dtype=np.int64)
        p = np.zeros((B, W), dtype=np.float32)
        for b, si in enumerate(rng.choice(len(self.streams), size=B, p=self.prob)):
            s = self.streams[si]
            n = len(s.y)
            start = int(rng.integers(0, max(n - W, 0) + 1))
            stop = min(start + W, n)
            m = stop - start
            x[b, :m], y[b, :m], p[b, :m] = s.x[start:stop], s.y[start:stop], s.p[start:stop]
            if m < W:  # repeat the last pose: padding stays plausible input, and is not scored
                x[b, m:] = s.x[stop - 1]
            if start > 0:  # no full receptive field here: do not score
                y[b, : cfg.receptive_field - 1] = IGNORE
        return torch.from_numpy(x), torch.from_numpy(y), torch.from_numpy(p), torch.from_numpy(y > 0)


def make_loss(weights: np.ndarray, cfg: GestureConfig):
    w = torch.as_tensor(weights, dtype=torch.float32)

    def loss_fn(model: GestureNet, batch) -> tuple[torch.Tensor, dict[str, float]]:
        x, y, p, gesture = batch
        logits, prog = model(x)
        ce = F.cross_entropy(logits.reshape(-1, logits.shape[-1]), y.reshape(-1), weight=w, ignore_index=IGNORE)
        pl = ((prog - p) ** 2)[gesture].mean() if bool(gesture.any()) else prog.sum() * 0.0
        with torch.no_grad():
            valid = y >= 0
            acc = (logits.argmax(-1) == y)[valid].float().mean() if bool(valid.any()) else torch.tensor(0.0)
        return ce + cfg.progress_weight * pl, {"ce": ce.item(), "progress_mse": pl.item(), "acc": acc.item()}

    return loss_fn


def predict(model: GestureNet, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Whole-sequence probabilities (T, 9) and progress (T,) with the torch model."""
    model.eval()
    with torch.no_grad():
        logits, prog = model(torch.from_numpy(np.asarray(x, dtype=np.float32))[None])
    return torch.softmax(logits[0], -1).numpy(), prog[0].numpy()


def quick_metrics(model: GestureNet, streams: list[StreamData]) -> dict[str, float]:
    """Validation figures logged during training (the full report is ``gesture_eval``)."""
    correct = total = mid_c = mid_n = 0
    err: list[np.ndarray] = []
    for s in streams:
        probs, prog = predict(model, s.x)
        pred = probs.argmax(1)
        v = s.y >= 0
        correct += int((pred == s.y)[v].sum())
        total += int(v.sum())
        mid = (s.y > 0) & (s.p >= 0.25) & (s.p <= 0.75)
        mid_c += int((pred == s.y)[mid].sum())
        mid_n += int(mid.sum())
        err.append(np.abs(prog - s.p)[s.y > 0])
    e = np.concatenate(err) if err else np.zeros(0)
    return {
        "frame_accuracy": correct / max(total, 1),
        "mid_accuracy": mid_c / max(mid_n, 1),
        "progress_mae": float(e.mean()) if e.size else float("nan"),
    }


EVENT_GRID = {"hold_frames": (1, 2, 4, 6, 8, 10, 12), "min_confidence": (0.0, 0.5, 0.7, 0.8, 0.9, 0.95)}


def tune_events(model: GestureNet, streams: list[StreamData]) -> dict[str, Any]:
    """The event settings with the best begin-event F1 on ``streams`` (ties: lower latency).

    Virtual players (and people) show the direction in the wind-up, a few frames before the
    button marks the onset; an undebounced detector then begins just before the segment, which
    the paper's matching rule (a begin inside its segment) counts as false.
    """
    from touche.runtime.recognizer import detect_events
    from trainers.gesture_eval import event_metrics

    preds = [predict(model, s.x) for s in streams]
    best: tuple[tuple[float, float], dict[str, Any], dict[str, Any]] | None = None
    for hold in EVENT_GRID["hold_frames"]:
        for conf in EVENT_GRID["min_confidence"]:
            ec = EventConfig(hold_frames=hold, min_confidence=conf)
            m = event_metrics([(s, detect_events(pr, pg, ec)) for s, (pr, pg) in zip(streams, preds)])
            f1 = m["f1"] if np.isfinite(m["f1"]) else -1.0
            lat = m["median_latency_ms"] if np.isfinite(m["median_latency_ms"]) else 1e9
            key = (f1, -lat)
            if best is None or key > best[0]:
                best = (key, asdict(ec), {k: m[k] for k in ("precision", "recall", "f1", "median_latency_ms", "false_per_minute")})
    assert best is not None
    return {"config": best[1], "metrics": best[2]}


# --- training -----------------------------------------------------------------------------
def resolve_config(run_dir: str | os.PathLike, cfg: GestureConfig) -> tuple[GestureConfig, bool]:
    """The config to train with: a run with a checkpoint resumes with the config it started."""
    run = RunDir(run_dir)
    if run.has_checkpoint():
        saved = GestureConfig.from_dict(run.checkpoint_meta()["config"])
        return dataclasses.replace(saved, steps=max(saved.steps, cfg.steps) if cfg.preset == saved.preset else saved.steps), True
    return cfg, False


def train_gesture(
    data: str | os.PathLike,
    run_dir: str | os.PathLike,
    cfg: GestureConfig,
    *,
    progress: bool = True,
    export_onnx: bool = True,
) -> dict[str, Any]:
    """Train (or resume) a recogniser on a gestures file; writes the bundle into ``run_dir``."""
    t_start = time.perf_counter()
    cfg, resumed = resolve_config(run_dir, cfg)
    torch.set_num_threads(max(1, int(cfg.threads)))
    torch.manual_seed(cfg.seed)
    data = Path(data)
    splits = load_split_streams(data, cfg)
    train, val = splits["train"], splits["val"] or splits["train"][:1]
    model = GestureNet(cfg)
    model.set_normalizer(FeatureNormalizer.fit([s.x for s in train]))
    weights = class_weights(train, cfg.class_balance)
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    run = RunDir(run_dir)
    write_json(run.path / "config.json", {"data": str(data.resolve()), **cfg.to_dict()})

    def set_lr(step: int, _scalars: dict[str, float]) -> None:  # cosine decay, a function of the step
        frac = min(step / max(cfg.steps, 1), 1.0)
        scale = cfg.lr_min_frac + (1 - cfg.lr_min_frac) * 0.5 * (1 + math.cos(math.pi * frac))
        for g in optimizer.param_groups:
            g["lr"] = cfg.lr * scale

    result = train_loop(
        model,
        optimizer,
        steps=cfg.steps,
        next_batch=WindowSampler(train, cfg),
        loss_fn=make_loss(weights, cfg),
        run=run,
        config=cfg.to_dict(),
        evaluate=lambda m: quick_metrics(m, val),
        eval_every=cfg.eval_every,
        checkpoint_every=cfg.checkpoint_every,
        desc=f"gesture {cfg.preset}",
        progress=progress,
        grad_clip=cfg.grad_clip,
        on_step=set_lr,
    )
    if not result["val"]:  # nothing left to train (the run had finished): report where it stands
        result["val"] = quick_metrics(model, val)
    events = tune_events(model, val) if cfg.tune_events else {"config": asdict(EventConfig())}
    train_s = time.perf_counter() - t_start
    summary = {
        "data": str(data.resolve()),
        "splits": {k: [s.name for s in v] for k, v in splits.items()},
        "train_frames": int(sum(len(s.y) for s in train)),
        "class_weights": [float(w) for w in weights],
        "steps": int(result["step"]),
        "resumed": resumed,
        "val": result["val"],
        "val_events": events.get("metrics"),
        "seconds": round(train_s, 1),
    }
    meta = bundle_meta(model, {"training": summary})
    meta["events"] = events["config"]
    save_model(run.path, MODEL_NAME, bundle_tensors(model), meta)
    if export_onnx:
        from trainers.gesture_export import export_onnx as _export

        _export(model, run.path / f"{MODEL_NAME}.onnx")
    return summary


# --- a toy stream (tests, smoke runs) -----------------------------------------------------
def toy_stream(
    name: str = "toy",
    *,
    seed: int = 0,
    n_gestures: int = 8,
    height_m: float = 1.75,
    fps: float = 90.0,
    labels: list[int] | None = None,
    flags: dict[int, int] | None = None,
) -> GestureStream:
    """A small synthetic stream: both hands sweep the sword along each class's direction.

    Idle frames (with a return movement) between strikes; strike ``i`` carries ``flags[i]``.
    Deliberately simple: for tests and smoke runs, not a substitute for the collector's
    virtual players.
    """
    rng = np.random.default_rng(seed)
    labels = labels if labels is not None else [int(v) for v in rng.integers(1, N_CLASSES, size=n_gestures)]
    eye = height_m * 0.93
    rest = np.array([0.12, eye - 0.45, -0.35])
    pos, segs = [], []
    cur = rest.copy()
    frame = 0
    for i, lab in enumerate(labels):
        idle = int(rng.integers(int(0.4 * fps), int(1.0 * fps)))
        dr, du = CLASS_DIRECTIONS[lab]
        d = np.array([dr, du, 0.0])
        start = rest - 0.25 * d
        # idle: drift back to the start of the next strike
        s = np.linspace(0, 1, idle)[:, None]
        pos.append(cur + (start - cur) * (3 * s**2 - 2 * s**3) + rng.normal(0, 0.004, (idle, 3)))
        frame += idle
        n = int(rng.integers(int(0.35 * fps), int(0.6 * fps)))
        s = np.linspace(0, 1, n)[:, None]
        pos.append(start + 0.5 * d * (3 * s**2 - 2 * s**3) + rng.normal(0, 0.004, (n, 3)))
        segs.append((frame, frame + n, lab, lab, (flags or {}).get(i, 0)))
        frame += n
        cur = start + 0.5 * d
    tail = int(0.5 * fps)
    pos.append(cur + rng.normal(0, 0.004, (tail, 3)))
    frame += tail
    right_p = np.concatenate(pos)
    # the blade points up and forward, tilting with the sweep
    vel = np.gradient(right_p, axis=0) * fps
    tilt = np.column_stack([-0.6 + 0.3 * vel[:, 1], -0.3 * vel[:, 0], np.zeros(frame)])
    right_q = Rotation.from_rotvec(tilt).as_quat()
    left_p = right_p + np.array([0.0, -0.12, 0.03])
    head_p = np.column_stack([np.zeros(frame), np.full(frame, eye), np.zeros(frame)]) + rng.normal(0, 0.003, (frame, 3))
    head_q = Rotation.from_euler("y", (rng.normal(0, 0.05) + 0.02 * np.sin(np.arange(frame) / fps))[:, None]).as_quat()
    t = np.arange(frame) / fps
    return GestureStream.from_segments(
        name, t, np.column_stack([head_p, head_q]), np.column_stack([left_p, right_q]),
        np.column_stack([right_p, right_q]), segs, fps=fps, subject=f"toy{seed}", source="toy", height_m=height_m,
    )
