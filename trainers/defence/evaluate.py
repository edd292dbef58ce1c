"""Evaluation of a trained defence model on held-out clips (paper: "Technical Evaluation").

For each held-out defence clip the model is rolled out autoregressively from the clip's first
pose, fed only the opponent's blade from the clip, as at run time (the numpy runtime of
``touche.runtime.synthesis``, no torch), and every frame is compared with the clip by the pose
difference D (Equation 1, bones plus the blade). ``report.json``:

* ``pose_difference`` {mean, median, std, n_frames} in m², beside the paper's
  (``paper``: mean 0.427, median 0.361, std 0.267, sword share 0.28);
* ``baseline_hold_first_pose``: D of a character that holds the clip's first pose (a floor
  for "reacting at all");
* ``per_bone_share``: the fraction of D that each bone carries (the blade is ``sword``);
* ``mpjpe_m``: mean per-joint position error;
* ``blade_contact_rate``: the share of held-out attacks (the strikes of the held-out clips) in
  which the character's blade comes within 5 cm of the attacker's blade, with the same figure
  for the clips themselves (``blade_contact_rate_ground_truth``). On the synthetic studio's
  data a character that only holds its guard already scores high on this (the strikes sweep
  through the guard), so the report adds the stricter ``blade_contact_rate_at_contact``:
  within ±3 frames (0.1 s) of each strike's scheduled contact frame (clips with ``strikes``),
  with the median lag of the model's closest approach within ±10 frames of that frame and the
  median distance between the blades at it;
* ``stability``: a 60 s rollout fed the held-out clips' opponent blades one after another:
  finite, near the floor, bones of the right length, no drift.

Plots: ``pose_difference.png`` (normalised histogram and kernel density estimate, Figure 5)
and ``training_curves.png``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from touche import ToucheError
from touche.data import Dataset, MocapClip
from touche.geometry import closest_points_segments
from touche.runtime.bundle import write_json
from touche.runtime.pose_difference import bone_names, pose_difference
from touche.runtime.synthesis import CharacterPose, DefenceNetwork, rollout
from touche.skeleton import Skeleton
from trainers.defence.config import PAPER
from trainers.defence.data import defence_split
from trainers.defence.plots import plot_pose_difference, plot_training_curves

CONTACT_M = 0.05
FLOOR_TOLERANCE_M = 0.10
BONE_TOLERANCE = 0.10  # mean relative bone-length error
AT_CONTACT_FRAMES = 3  # ±0.1 s around a strike's scheduled contact
LAG_FRAMES = 10  # the closest approach is looked for within ±1/3 s of the contact
ATTACK_SPEED = 1.0  # m/s of the attacker's tip: faster is part of an attack


def held_out_clips(net: DefenceNetwork, mocap: str | Path) -> tuple[list[MocapClip], str]:
    """The run's test clips when the file holds them, else the file's own 80/20 split."""
    with Dataset.open(mocap, kind="mocap") as ds:
        names = list(net.meta.get("split", {}).get("test", []))
        source = "run"
        if not names or any(n not in ds for n in names):
            names, source = defence_split(ds)["test"], "file"
        if ds.skeleton.n_joints != net.n_joints:
            raise ToucheError(f"{mocap}: its skeleton has {ds.skeleton.n_joints} joints, the model {net.n_joints}")
        return [ds.read_clip(n) for n in names], source


def blade_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) closest distance between blades (N, 2, 3) and (N, 2, 3)."""
    return closest_points_segments(a[:, 0], a[:, 1], b[:, 0], b[:, 1])[2]


def detect_attacks(opponent_sword: np.ndarray, fps: float, speed: float = ATTACK_SPEED, gap: int = 10, min_len: int = 6) -> list[tuple[int, int]]:
    """[start, stop) frames of the attacks in a clip, found from the attacker's tip speed.

    An attack is a run of frames where the tip moves faster than ``speed`` (m/s), runs closer
    than ``gap`` frames being one attack (wind-up, strike, recoil), at least ``min_len`` long.
    """
    tip = np.asarray(opponent_sword, np.float64)[:, 0]
    if len(tip) < 2:
        return []
    v = np.linalg.norm(np.diff(tip, axis=0), axis=1) * fps
    active = np.concatenate([v > speed, [False]])
    idx = np.flatnonzero(active)
    if not len(idx):
        return []
    runs, start, last = [], idx[0], idx[0]
    for i in idx[1:]:
        if i - last > gap:
            runs.append((start, last + 1))
            start = i
        last = i
    runs.append((start, last + 1))
    return [(int(a), int(b)) for a, b in runs if b - a >= min_len]


def attack_windows(clip: MocapClip) -> tuple[list[tuple[int, int]], str]:
    """[start, stop) frames of each attack of a defence clip, and where they came from.

    The clip's ``strikes`` (start to end frame) when it has them (the synthetic fighter's
    ground truth), else :func:`detect_attacks` (imported or real takes).
    """
    strikes = clip.attrs.get("strikes")
    if isinstance(strikes, list) and strikes:
        return [(int(s["start"]), min(int(s["end"]) + 1, clip.n_frames)) for s in strikes], "strikes"
    found = detect_attacks(clip.opponent_sword, clip.fps)
    return (found, "detected") if found else ([(0, clip.n_frames)], "clip")


def contact_frames(clip: MocapClip, windows: list[tuple[int, int]], d_gt: np.ndarray) -> list[int | None]:
    """The frame of each attack where the clip's own blades meet (its ``strikes``' contact frame,
    else the closest approach of the clip's blades within 5 cm), None when they do not meet."""
    strikes = clip.attrs.get("strikes")
    if isinstance(strikes, list) and strikes and all("contact" in s for s in strikes):
        return [int(s["contact"]) for s in strikes]
    out: list[int | None] = []
    for a, b in windows:
        k = a + int(np.argmin(d_gt[a:b]))
        out.append(k if d_gt[k] <= CONTACT_M else None)
    return out


def evaluate_clip(net: DefenceNetwork, skeleton: Skeleton, clip: MocapClip) -> dict[str, Any]:
    r = rollout(net, CharacterPose.of_clip(clip, 0), clip.opponent_sword)
    gt_pos, gt_sword = clip.joint_pos.astype(np.float64), clip.sword.astype(np.float64)
    per_bone = pose_difference(skeleton, r["joint_pos"][1:], r["sword"][1:], gt_pos[1:], gt_sword[1:], per_bone=True)
    mpjpe = np.linalg.norm(r["joint_pos"][1:] - gt_pos[1:], axis=-1).mean(axis=-1)
    # the baseline of a character that holds its first pose (what "not reacting" scores)
    static = pose_difference(skeleton, gt_pos[:1], gt_sword[:1], gt_pos[1:], gt_sword[1:])
    d_pred = blade_distance(r["sword"], clip.opponent_sword.astype(np.float64))
    d_gt = blade_distance(gt_sword, clip.opponent_sword.astype(np.float64))
    d_static = blade_distance(np.repeat(gt_sword[:1], clip.n_frames, axis=0), clip.opponent_sword.astype(np.float64))
    wins, source = attack_windows(clip)
    k = AT_CONTACT_FRAMES
    contacts = contact_frames(clip, wins, d_gt)
    at = [(max(c - k, 0), min(c + k + 1, clip.n_frames)) for c in contacts if c is not None]
    # when, within ±LAG_FRAMES of the clip's contact frame, the model's blade comes closest (the
    # whole window would find the guard, where the synthetic fighters' blades rest crossed)
    lag = []
    for c in contacts:
        if c is not None:
            lo = max(c - LAG_FRAMES, 0)
            lag.append(lo + int(np.argmin(d_pred[lo : c + LAG_FRAMES + 1])) - c)
    return {
        "lag": lag,
        "at_contact_distance": [float(d_pred[c]) for c in contacts if c is not None],
        "attacks_from": source,
        "at_contact": [bool(d_pred[a:b].min() <= CONTACT_M) for a, b in at],
        "at_contact_gt": [bool(d_gt[a:b].min() <= CONTACT_M) for a, b in at],
        "at_contact_static": [bool(d_static[a:b].min() <= CONTACT_M) for a, b in at],
        "per_bone": per_bone,
        "static": static,
        "mpjpe": mpjpe,
        "contact": [bool(d_pred[a:b].min() <= CONTACT_M) for a, b in wins],
        "contact_gt": [bool(d_gt[a:b].min() <= CONTACT_M) for a, b in wins],
        "contact_static": [bool(d_static[a:b].min() <= CONTACT_M) for a, b in wins],
        "closest": [float(d_pred[a:b].min()) for a, b in wins],
        "rollout": r,
    }


def stability(net: DefenceNetwork, skeleton: Skeleton, clips: list[MocapClip], seconds: float = 60.0) -> dict[str, Any]:
    """A long rollout fed the clips' opponent blades in turn (looped): does it stay sane?"""
    n = int(round(seconds * float(net.meta.get("fps", 30.0))))
    blades = np.concatenate([c.opponent_sword for c in clips]).astype(np.float64)
    blades = np.concatenate([blades] * int(np.ceil(n / len(blades))))[:n]
    r = rollout(net, CharacterPose.of_clip(clips[0], 0), blades)
    p = r["joint_pos"]
    finite = bool(np.all(np.isfinite(p)) and np.all(np.isfinite(r["sword"])))
    lowest = p[..., 1].min(axis=1)  # (N,) the lowest joint of each frame
    bones = np.asarray(skeleton.bones())
    rest = np.linalg.norm(skeleton.offsets[bones[:, 1]], axis=-1)
    length = np.linalg.norm(p[:, bones[:, 1]] - p[:, bones[:, 0]], axis=-1)
    bone_err = float(np.mean(np.abs(length - rest) / np.maximum(rest, 1e-6))) if finite else float("inf")
    drift = float(np.max(np.linalg.norm(p[:, 0, [0, 2]] - p[0, 0, [0, 2]], axis=-1))) if finite else float("inf")
    first = clips[0]
    floor0 = float(first.joint_pos[..., 1].min(axis=1).mean())
    out = {
        "seconds": seconds,
        "frames": n,
        "finite": finite,
        "max_abs_position_m": float(np.max(np.abs(p))) if finite else float("inf"),
        "lowest_joint_m": {"min": float(lowest.min()), "max": float(lowest.max()), "clip_mean": floor0},
        "root_drift_m": drift,
        "bone_length_error": bone_err,
        "blade_length_m": {
            "min": float(np.linalg.norm(r["sword"][:, 0] - r["sword"][:, 1], axis=-1).min()),
            "max": float(np.linalg.norm(r["sword"][:, 0] - r["sword"][:, 1], axis=-1).max()),
        },
    }
    out["stable"] = bool(
        finite
        and abs(out["lowest_joint_m"]["min"] - floor0) <= FLOOR_TOLERANCE_M
        and abs(out["lowest_joint_m"]["max"] - floor0) <= FLOOR_TOLERANCE_M
        and bone_err <= BONE_TOLERANCE
        and drift <= 0.5
        and out["max_abs_position_m"] < 3.0
    )
    return out


def evaluate_run(run_dir: str | Path, mocap: str | Path, out: str | Path | None = None, plots: str | Path | None = None) -> dict[str, Any]:
    net = DefenceNetwork.load(run_dir)
    skeleton = net.skeleton
    clips, split_source = held_out_clips(net, mocap)
    if not clips:
        raise ToucheError(f"{mocap}: no held-out defence clips to evaluate on")
    results = [evaluate_clip(net, skeleton, c) for c in clips]
    per_bone = np.concatenate([r["per_bone"] for r in results])  # (frames, bones)
    d = per_bone.sum(axis=1)
    names = bone_names(skeleton)
    share = per_bone.sum(axis=0) / max(float(per_bone.sum()), 1e-12)
    contact = [x for r in results for x in r["contact"]]
    contact_gt = [x for r in results for x in r["contact_gt"]]
    report: dict[str, Any] = {
        "model": str(Path(run_dir)),
        "mocap": str(mocap),
        "split": split_source,
        "n_clips": len(clips),
        "pose_difference": {"mean": float(d.mean()), "median": float(np.median(d)), "std": float(d.std()), "n_frames": int(d.size), "unit": "m^2"},
        "paper": PAPER,
        "baseline_hold_first_pose": {
            "mean": float(np.concatenate([r["static"] for r in results]).mean()),
            "unit": "m^2",
            "blade_contact_rate": float(np.mean([x for r in results for x in r["contact_static"]])),
            "blade_contact_rate_at_contact": _rate([x for r in results for x in r["at_contact_static"]]),
        },
        "per_bone_share": {n: float(s) for n, s in zip(names, share)},
        "mpjpe_m": float(np.concatenate([r["mpjpe"] for r in results]).mean()),
        "blade_contact_rate": float(np.mean(contact)),
        "blade_contact_rate_ground_truth": float(np.mean(contact_gt)),
        "contact_threshold_m": CONTACT_M,
        "blade_contact_rate_at_contact": _rate([x for r in results for x in r["at_contact"]]),
        "blade_contact_rate_at_contact_ground_truth": _rate([x for r in results for x in r["at_contact_gt"]]),
        "at_contact_frames": AT_CONTACT_FRAMES,
        "closest_approach_lag_frames_median": _median([x for r in results for x in r["lag"]]),
        "blade_distance_at_contact_m_median": _median([x for r in results for x in r["at_contact_distance"]]),
        "n_attacks": len(contact),
        "attacks_from": sorted({r["attacks_from"] for r in results}),
        "clips": [
            {
                "name": c.name,
                "frames": c.n_frames,
                "pose_difference_mean": float(r["per_bone"].sum(axis=1).mean()) if len(r["per_bone"]) else 0.0,
                "mpjpe_m": float(r["mpjpe"].mean()) if len(r["mpjpe"]) else 0.0,
                "attacks": len(r["contact"]),
                "contacts": int(np.sum(r["contact"])),
                "median_closest_m": float(np.median(r["closest"])),
            }
            for c, r in zip(clips, results)
        ],
        "stability": stability(net, skeleton, clips),
    }
    if out is not None:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        write_json(out, report)
    if plots is not None:
        plot_pose_difference(d, Path(plots) / "pose_difference.png")
        plot_training_curves(Path(run_dir), Path(plots) / "training_curves.png")
    return report


def _median(values: list[float]) -> float | None:
    return float(np.median(values)) if values else None


def _rate(flags: list[bool]) -> float | None:
    return float(np.mean(flags)) if flags else None


def short_rollout_scores(net: DefenceNetwork, skeleton: Skeleton, clips: list[MocapClip], frames: int = 90, n_clips: int = 8) -> dict[str, float]:
    """Mean pose difference of 3-second rollouts on a few held-out clips (validation during training)."""
    d = []
    for c in clips[:n_clips]:
        n = min(frames, c.n_frames)
        r = rollout(net, CharacterPose.of_clip(c, 0), c.opponent_sword[:n])
        d.append(pose_difference(skeleton, r["joint_pos"][1:], r["sword"][1:], c.joint_pos[1:n], c.sword[1:n]))
    return {"rollout_pose_difference": float(np.mean(np.concatenate(d)))} if d else {}
