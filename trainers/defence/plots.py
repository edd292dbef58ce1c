"""The defence model's plots: the pose difference (the paper's Figure 5) and the training curves."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from trainers.defence.config import PAPER
from trainers.plotting import figure
from trainers.rundir import RunDir


def plot_pose_difference(d: np.ndarray, path: Path) -> Path:
    """Figure 5: normalised histogram and kernel density estimate of the per-frame D."""
    from scipy.stats import gaussian_kde

    path.parent.mkdir(parents=True, exist_ok=True)
    fig = figure(6.4, 4.0)
    ax = fig.add_subplot()
    hi = float(np.percentile(d, 99.5)) if d.size else 1.0
    ax.hist(d, bins=50, range=(0.0, hi), density=True, alpha=0.5, color="tab:blue", label="histogram")
    pos = d[d > 0]
    if pos.size > 2 and np.std(np.log(pos)) > 0:
        # D is positive and skewed (a sharp peak near 0.1 m², a long tail): the estimate is made
        # on log D and mapped back (density of D = density of log D / D), which follows the peak
        # without spilling below 0 the way a Gaussian kernel on D itself does
        xs = np.linspace(hi / 600.0, hi, 300)
        density = gaussian_kde(np.log(pos))(np.log(xs)) / xs * (pos.size / d.size)
        ax.plot(xs, density, color="tab:blue", label="kernel density (on log D)")
    ax.axvline(float(np.mean(d)), color="tab:blue", ls="--", label=f"mean {np.mean(d):.3f} m²")
    ax.axvline(PAPER["mean"], color="tab:red", ls=":", label=f"paper mean {PAPER['mean']} m²")
    ax.set_xlabel("pose difference D (m²)")
    ax.set_ylabel("density")
    ax.set_title("Pose difference, model rollout vs held-out clips")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    return path


def plot_training_curves(run_dir: Path, path: Path) -> Path | None:
    log = run_dir / "log.jsonl"
    if not log.exists():
        return None
    records = RunDir(run_dir).read_log()
    train = [r for r in records if "loss" in r]
    val = [r for r in records if "val" in r]
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = figure(9.0, 3.6)
    ax1, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    if train:
        steps = [r["step"] for r in train]
        ax1.plot(steps, [r.get("sse", r["loss"]) for r in train], label="train SSE (noisy input)")
    if val:
        ax1.plot([r["step"] for r in val], [r["val"].get("sse", np.nan) for r in val], "o-", label="held-out SSE (one step)")
        ax2.plot([r["step"] for r in val], [r["val"].get("rollout_pose_difference", np.nan) for r in val], "o-", color="tab:green")
    ax1.set_yscale("log")
    ax1.set_xlabel("step")
    ax1.set_ylabel("sum of squared differences (normalised)")
    ax1.legend()
    ax2.axhline(PAPER["mean"], color="tab:red", ls=":", label="paper mean D")
    ax2.set_xlabel("step")
    ax2.set_ylabel("3 s rollout pose difference (m²)")
    ax2.legend()
    fig.tight_layout()
    fig.savefig(path)
    return path
