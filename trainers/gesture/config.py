"""The gesture recogniser's config: one dataclass for the network, the features and training.

It is saved with every checkpoint (``checkpoint.json``) and in the bundle (``gesture.json``).
Defaults are the paper's network; :data:`PRESETS` hold the training settings of ``--preset``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

from touche.data import N_CLASSES
from touche.features.gesture import DEFAULT_SKIP_FLAGS, FeatureSpec
from trainers.configs import Config, from_preset

CLASS_BALANCE = ("inverse", "sqrt", "none")
# the paper's figure ("Technical Evaluation", Figure 3): class accuracy "around 80 %" in the
# middle of gestures, on its held-out 20 % of real players' (augmented) recordings
PAPER = {"mid_accuracy": 0.80}


@dataclass
class GestureConfig(Config):
    LABEL: ClassVar[str] = "gesture"
    # architecture (the paper's network)
    channels: int = 100
    kernel_size: int = 4
    dilations: tuple[int, ...] = (4, 1)
    dropout: float = 0.5
    n_classes: int = N_CLASSES
    # the progress head's own causal convolutions (kernel_size, these dilations, progress_channels);
    # empty: the paper's network, both heads on the layers above
    progress_dilations: tuple[int, ...] = ()
    progress_channels: int = 100
    progress_dropout: float = 0.5  # dropout after each of those layers
    # features
    fps: float = 90.0
    head_time_constant_s: float = 0.5
    feature_rates: bool = False  # also each feature's change per second (FeatureSpec.rates); the paper's: False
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
    tune_events: bool = True  # choose the event debounce / confidence on the validation split ...
    event_latency_cost: float = 0.0  # ... by begin-event F1 less this per second of median latency
    # early detection: what the loss rewards and the windows it sees (data.training_batch)
    mirror: float = 0.5  # share of training windows mirrored left <-> right, their classes with them
    # share of training windows whose controller orientations (and their rates) read 0: the
    # network learns the classes from the hands' paths too (real strikes from mocap, whose blade is
    # estimated from a hand, are read better; "none" less well: docs/gesture-recogniser.md, "Real motion")
    orientation_dropout: float = 0.0
    early_weight: float = 0.0  # extra cross-entropy weight of a strike's first frames: 1 + this at its onset ...
    early_span: float = 0.5  # ... falling linearly to 1 at this true progress
    guard_s: float = 0.1  # "none" frames up to this long before a strike's onset or after its end ...
    guard_weight: float = 0.0  # ... get this extra weight (a begin there is a false begin)
    splits: dict[str, float] = field(default_factory=lambda: {"train": 0.7, "val": 0.15, "test": 0.15})

    def check(self) -> None:
        self.require(bool(self.dilations) and all(d >= 1 for d in self.dilations), "dilations", "positive integers")
        self.require(all(d >= 1 for d in self.progress_dilations), "progress_dilations", "positive integers (or none)")
        self.at_least(1, "channels", "progress_channels", "kernel_size", "n_classes", "steps", "batch_size", "window", "threads",
                      "eval_every", "checkpoint_every")
        self.at_least(0, "weight_decay", "progress_weight", "grad_clip", "head_time_constant_s", "early_weight",
                      "guard_s", "guard_weight", "event_latency_cost")
        self.require(0.0 <= self.mirror <= 1.0, "mirror", "in [0, 1]")
        self.require(0.0 <= self.orientation_dropout <= 1.0, "orientation_dropout", "in [0, 1]")
        self.require(0.0 < self.early_span <= 1.0, "early_span", "in (0, 1]")
        self.require(0.0 <= self.dropout < 1.0, "dropout", "in [0, 1)")
        self.require(0.0 <= self.progress_dropout < 1.0, "progress_dropout", "in [0, 1)")
        self.require(self.lr > 0, "lr", "positive")
        self.require(self.fps > 0, "fps", "positive")
        self.require(0.0 <= self.lr_min_frac <= 1.0, "lr_min_frac", "in [0, 1]")
        self.require(self.class_balance in CLASS_BALANCE, "class_balance", " or ".join(CLASS_BALANCE))

    @property
    def receptive_field(self) -> int:
        """Frames each output sees: the wider of the class layers and the progress layers."""
        return 1 + (self.kernel_size - 1) * max(sum(self.dilations), sum(self.progress_dilations))

    @property
    def features(self) -> FeatureSpec:
        return FeatureSpec(fps=self.fps, head_time_constant_s=self.head_time_constant_s, rates=self.feature_rates)


PRESETS: dict[str, dict[str, Any]] = {
    # reaches the recogniser's quality bar (tests/trainers/test_gesture_quality.py) on the embedded sample (x6 augmented) in minutes on 2 cores
    # (one thread: on a shared 2-core machine two torch threads contend and run ~5x slower);
    # 2800 steps: the sample's players move between their strikes (collector.player_moves), and the
    # network goes on learning when a strike starts. Three seeds against 1600 steps: held-out begin F1
    # 0.929-0.951 against 0.927-0.935, "none" kept 0.88-0.89 against 0.86, real mid accuracy
    # 0.56-0.63 against 0.47-0.68, real "none" kept 0.54-0.59 against ~0.50. 3200 and 6400 steps
    # gave more (F1 0.942-0.946, 0.948-0.957) but would break train all's 4 minutes (docs/training.md);
    # docs/notes/issue-15-strikes.md, part 5. 800 -> 1600 had given mid 0.933 -> 0.940.
    # The early-detection loss (early_weight 3, guard_weight 3, class_balance none,
    # event_latency_cost 0.5) is a choice, not the default: held-out mid accuracy 0.85-0.93 over five runs
    # The progress head reads three layers of its own (48 channels, dilations 8, 4, 1: 40 frames,
    # 0.44 s, a whole fast strike; dropout 0.1) while the class head keeps the paper's 16 frames:
    # held-out progress MAE 0.072-0.075 over three seeds against 0.111-0.118, the rest unchanged
    # within the seeds' spread (docs/notes/issue-15-strikes.md, part 4). A 40-frame class head
    # was better on the virtual players but worse on the real strikes.
    # feature_rates: the network also reads each feature's change per second (FeatureSpec.rates), which
    # shows the instant a still blade starts to move; the paper's first layer, dilated by 4, sees the poses
    # four frames apart. Three seeds against the 14 features: held-out begin F1 under 100 ms of latency
    # (the frontier of bench_begin_events) 0.925-0.936 against 0.73, "none" kept 0.93-0.94 against
    # 0.88-0.89, mid accuracy 0.952-0.956 against 0.935-0.942, MAE 0.062-0.063 against 0.070-0.075. With
    # them the tuning can buy latency: event_latency_cost 0.3 gave held-out F1 0.954-0.961 at 156-200 ms
    # against 0.954-0.961 at 178-233 ms (docs/notes/issue-15-strikes.md, part 6). On the player whose
    # wind-up flows into its cut (part 7) a strike's start is less sharp, and 0.3 bought latency with F1
    # (held-out 0.935-0.942 at 133-167 ms over three seeds); 0.1 gives 0.935-0.959 at 133-211 ms.
    "quick": {"preset": "quick", "steps": 2800, "batch_size": 16, "window": 256, "lr": 3e-3, "eval_every": 100, "threads": 1,
              "progress_dilations": (8, 4, 1), "progress_channels": 48, "progress_dropout": 0.1, "feature_rates": True,
              "event_latency_cost": 0.1},
    # the paper: batches of 175 sequences of 2000 frames, 6200 epochs (~one batch per epoch
    # on the paper's 7x augmented 11 minutes)
    "paper": {"preset": "paper", "steps": 6200, "batch_size": 175, "window": 2000, "lr": 1e-3, "eval_every": 200, "checkpoint_every": 100},
    # a few steps on tiny data (tests, CI)
    "smoke": {"preset": "smoke", "steps": 6, "batch_size": 4, "window": 96, "eval_every": 3, "checkpoint_every": 3, "threads": 1},
}


def preset_config(name: str, **overrides: Any) -> GestureConfig:
    """Preset ``name`` with ``overrides`` (any field) merged over it."""
    return from_preset(GestureConfig, PRESETS, name, overrides)
