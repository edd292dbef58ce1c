"""The recogniser's plots: the paper's Figure 3, the confusion matrix, the training curves."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from touche.data import CLASSES, N_CLASSES
from trainers.plotting import figure
from trainers.rundir import RunDir

DPI = 110


def plot_figure3(report: dict[str, Any], path: str | os.PathLike) -> None:
    """Class accuracy and progress prediction across the true progress of gestures (Figure 3)."""
    fig = figure(7, 4.2, dpi=DPI)
    ax = fig.add_subplot(1, 1, 1)
    env = report["progress_envelopes"]
    centres = np.array([(a + b) / 2 for a, b in env["bins"]])
    true = np.array(env["true_mean"], dtype=float)
    pred = np.array(env["pred_mean"], dtype=float)
    e50, e95 = np.array(env["abs_error_50"], dtype=float), np.array(env["abs_error_95"], dtype=float)
    ax.fill_between(centres, np.clip(true - e95, 0, 1), np.clip(true + e95, 0, 1), color="#9ecae1", alpha=0.5, label="95 % of progress predictions")
    ax.fill_between(centres, np.clip(true - e50, 0, 1), np.clip(true + e50, 0, 1), color="#4292c6", alpha=0.6, label="50 % of progress predictions")
    ax.plot(centres, true, color="#08306b", lw=2, label="true progress")
    ax.plot(centres, pred, color="#6baed6", lw=2, label="predicted progress (mean)")
    ax.plot(centres, report["accuracy_by_progress"]["accuracy"], "--", color="#31a354", lw=2, label="class accuracy")
    for label, other in report.get("compare", {}).items():
        ax.plot(centres, other["accuracy_by_progress"]["accuracy"], ":", color="#a1d99b", lw=2, label=f"class accuracy ({label})")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("true gesture progress")
    ax.set_ylabel("accuracy / progress")
    ax.set_title(f"Gesture class and progress prediction (mid accuracy {report['mid_accuracy']:.3f})")
    ax.legend(loc="lower right", fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)


def plot_accuracy_by_progress(reports: dict[str, dict[str, Any]], path: str | os.PathLike) -> None:
    """Class accuracy across true progress (Figure 3's green line) of one recogniser on several
    data sets side by side (``reports``: label -> report), the frames per bin in the legend."""
    fig = figure(7, 5.0, dpi=DPI)
    ax = fig.add_subplot(1, 1, 1)
    for label, report in reports.items():
        by = report["accuracy_by_progress"]
        centres = [(a + b) / 2 for a, b in report["progress_envelopes"]["bins"]]
        acc = [np.nan if a is None else a for a in by["accuracy"]]
        mid = report.get("mid_accuracy")
        ax.plot(centres, acc, marker="o", lw=2,
                label=f"{label} (mid {mid:.2f}, {int(np.sum(by['frames']))} gesture frames)" if mid is not None else label)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("true gesture progress")
    ax.set_ylabel("class accuracy")
    ax.set_title("Class accuracy by progress (Figure 3's green line)")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), fontsize=7)  # below: the lines fill the axes
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)


def plot_confusion(report: dict[str, Any], path: str | os.PathLike) -> None:
    m = np.array(report["confusion"]["matrix"], dtype=float)
    rows = m / np.maximum(m.sum(axis=1, keepdims=True), 1)
    fig = figure(6.2, 5.4, dpi=DPI)
    ax = fig.add_subplot(1, 1, 1)
    im = ax.imshow(rows, cmap="Blues", vmin=0, vmax=1)
    ax.set_xticks(range(N_CLASSES), CLASSES, rotation=45, ha="right", fontsize=8)
    ax.set_yticks(range(N_CLASSES), CLASSES, fontsize=8)
    for i in range(N_CLASSES):
        for j in range(N_CLASSES):
            if rows[i, j] >= 0.01:
                ax.text(j, i, f"{rows[i, j]:.2f}", ha="center", va="center", fontsize=6, color="white" if rows[i, j] > 0.5 else "black")
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title("Confusion (row-normalised frames)")
    fig.colorbar(im, ax=ax, fraction=0.046)
    fig.tight_layout()
    fig.savefig(path)


def plot_training(log: list[dict[str, Any]], path: str | os.PathLike) -> None:
    train = [r for r in log if "loss" in r]
    val = [r for r in log if "val" in r]
    fig = figure(8, 3.6, dpi=DPI)
    ax1, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    if train:
        steps = [r["step"] for r in train]
        for key in ("loss", "ce", "progress_mse"):
            if key in train[0]:
                ax1.plot(steps, [r.get(key) for r in train], label=key)
        ax1.set_yscale("log")
    ax1.set_xlabel("step")
    ax1.set_title("training losses")
    ax1.legend(fontsize=7)
    if val:
        steps = [r["step"] for r in val]
        for key in ("frame_accuracy", "mid_accuracy", "progress_mae"):
            ax2.plot(steps, [r["val"].get(key) for r in val], marker="o", label=key)
    ax2.set_xlabel("step")
    ax2.set_title("validation")
    ax2.set_ylim(0, 1.02)
    ax2.legend(fontsize=7)
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)


def write_plots(report: dict[str, Any], run_dir: str | os.PathLike, out_dir: str | os.PathLike) -> list[Path]:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "figure3.png", out / "confusion.png", out / "training.png"]
    plot_figure3(report, paths[0])
    plot_confusion(report, paths[1])
    plot_training(RunDir(run_dir).read_log(), paths[2])
    return paths
