"""The defence model's config, its presets and the paper's figures.

Paper ("Animation Synthesis"): two dense hidden layers of 55 ReLU units, dropout 0.3, one
parameterisation per point of a 4 × 4 × 2 grid over a 120 × 200 × 70 cm interaction region;
Adam, learning rate 1e-4, batches of 32, 300,000 steps, a regularisation factor of 100.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from trainers.configs import Config, from_preset

PAPER_REGION_M = (1.2, 2.0, 0.7)  # width (X), height (Y), depth (Z)
# the paper's pose difference D on its held-out clips ("Technical Evaluation", Figure 5)
PAPER = {"mean": 0.427, "median": 0.361, "std": 0.267, "sword_share": 0.28, "unit": "m^2"}


@dataclass
class DefenceConfig(Config):
    LABEL: ClassVar[str] = "defence"
    grid: tuple[int, int, int] = (4, 4, 2)
    region_size: tuple[float, float, float] = PAPER_REGION_M
    region_lo: tuple[float, float, float] | None = None  # None: centred on the training tips
    hidden: tuple[int, ...] = (55, 55)
    residual: bool = False  # predict the change from the current frame instead of the pose
    dropout: float = 0.3
    lr: float = 1e-4
    lr_final: float | None = None  # cosine decay to this rate; None keeps it constant
    batch: int = 32
    steps: int = 300_000
    reg: float = 100.0  # L2: reg × mean of the squared weights
    grid_reg: float = 1.0  # pulls each grid point's weights towards the grid's mean
    noise_pos_m: float = 0.02
    noise_rot_rad: float = 0.05
    noise_blade_m: float = 0.03
    rollout_every: int = 0  # 0: no rollouts, noise only
    rollout_len: int = 30
    rollout_windows: int = 64
    rollout_share: float = 0.5
    eval_every: int = 2000
    checkpoint_every: int = 2000
    seed: int = 0
    preset: str = "custom"

    def check(self) -> None:
        self.require(all(n >= 1 for n in self.grid), "grid", "3 positive integers")
        self.require(all(s > 0 for s in self.region_size), "region_size", "3 positive sizes (m)")
        self.require(all(h >= 1 for h in self.hidden), "hidden", "positive layer sizes")
        self.require(0.0 <= self.dropout < 1.0, "dropout", "in [0, 1)")
        self.require(self.lr > 0, "lr", "positive")
        self.require(self.lr_final is None or self.lr_final > 0, "lr_final", "positive or null")
        self.require(0.0 <= self.rollout_share <= 1.0, "rollout_share", "in [0, 1]")
        self.at_least(1, "batch", "steps", "rollout_len", "rollout_windows", "eval_every", "checkpoint_every")
        self.at_least(0, "reg", "grid_reg", "noise_pos_m", "noise_rot_rad", "noise_blade_m", "rollout_every")


PRESETS: dict[str, dict[str, Any]] = {
    # the paper's settings (lr 1e-4, batch 32, 300k steps, regularisation 100)
    "paper": {"preset": "paper", "rollout_every": 5000, "rollout_windows": 64},
    # minutes on two busy cores: larger rate and batch, decayed, far fewer steps
    "quick": {
        "preset": "quick", "lr": 2e-3, "lr_final": 1e-4, "batch": 64, "steps": 3500, "reg": 10.0,
        "rollout_every": 200, "rollout_len": 60, "rollout_windows": 96, "eval_every": 500, "checkpoint_every": 500,
    },
    # a few steps on a tiny fixture (tests)
    "smoke": {
        "preset": "smoke", "grid": (2, 2, 2), "hidden": (32, 32), "lr": 3e-3, "batch": 64, "steps": 20, "reg": 1.0,
        "rollout_every": 10, "rollout_len": 8, "rollout_windows": 8, "eval_every": 10, "checkpoint_every": 10,
    },
}


def preset_config(name: str, **overrides: Any) -> DefenceConfig:
    """Preset ``name`` with ``overrides`` (any field) merged over it."""
    return from_preset(DefenceConfig, PRESETS, name, overrides)
