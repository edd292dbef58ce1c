"""The defence model's data: clips as training examples, noise on the fed-back pose, rollouts.

Training for feedback (the pose is fed back at run time): both

* **noise on the fed-back pose** (:func:`perturb`): the character's joint positions, joint
  rotations and blade (also its blade 3 and 6 frames back) are perturbed before the features
  are computed, with a random scale per example, while the target stays the clean next frame;
* **short rollouts** (:func:`rollout_states`, DAgger-style): the current model is rolled out
  for ``rollout_len`` frames from random training frames (numpy runtime, no gradient); the
  states it visits, paired with the ground-truth next frames, make ``rollout_share`` of each
  batch, so the model learns to come back from its own drift.

No torch here. Glossary: B batch, J joints, N frames, M examples.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from touche import ToucheError
from touche.data import Dataset, MocapClip
from touche.data.store import assign_fractions
from touche.features import defence as F
from touche.runtime.synthesis import DefenceNetwork
from touche.skeleton import Skeleton
from trainers.defence.config import DefenceConfig


@dataclass
class ClipFrames:
    """Defence clips concatenated: per-frame arrays and, per example, its frame indices."""

    pos: np.ndarray  # (N, J, 3)
    axes: np.ndarray  # (N, J, 6)
    sword: np.ndarray  # (N, 2, 3)
    opp: np.ndarray  # (N, 2, 3)
    t: np.ndarray  # (M,) frame of each example (its target is t + 1, in the same clip)
    hist: np.ndarray  # (M, 2) frames t-3, t-6, clamped to the clip's first frame
    clip_start: np.ndarray  # (M,) first frame of the example's clip
    clip_stop: np.ndarray  # (M,) one past the last frame of the example's clip
    names: list[str] = field(default_factory=list)

    @classmethod
    def of(cls, clips: list[MocapClip]) -> ClipFrames:
        pos, axes, sword, opp, t, hist, a_, b_ = [], [], [], [], [], [], [], []
        base = 0
        for c in clips:
            n = c.n_frames
            pos.append(c.joint_pos.astype(np.float64))
            axes.append(F.rotation_axes(c.joint_rot))
            sword.append(c.sword.astype(np.float64))
            opp.append(c.opponent_sword.astype(np.float64))
            if n >= 2:
                t.append(base + np.arange(n - 1))
                hist.append(base + F.history_indices(n)[:-1])
                a_.append(np.full(n - 1, base))
                b_.append(np.full(n - 1, base + n))
            base += n
        if not t:
            raise ToucheError("no defence clip has two frames or more to learn from")
        return cls(
            np.concatenate(pos), np.concatenate(axes), np.concatenate(sword), np.concatenate(opp),
            np.concatenate(t), np.concatenate(hist), np.concatenate(a_), np.concatenate(b_), [c.name for c in clips],
        )

    def __len__(self) -> int:
        return len(self.t)

    def state(self, i: np.ndarray) -> dict[str, np.ndarray]:
        """The ground-truth state of examples ``i``: the inputs of :func:`features_of`."""
        t, h = self.t[i], self.hist[i]
        return {"pos": self.pos[t], "axes": self.axes[t], "sword": self.sword[t], "sword_hist": self.sword[h]}

    def features_of(self, i: np.ndarray, state: dict[str, np.ndarray]) -> np.ndarray:
        t, h = self.t[i], self.hist[i]
        return F.input_features_axes(state["pos"], state["axes"], state["sword"], state["sword_hist"], self.opp[t], self.opp[h])

    def targets(self, i: np.ndarray) -> np.ndarray:
        n = self.t[i] + 1
        return F.output_vector_axes(self.pos[n], self.axes[n], self.sword[n])

    def tips(self, i: np.ndarray) -> np.ndarray:
        return self.opp[self.t[i], 0]


def perturb(state: dict[str, np.ndarray], cfg: DefenceConfig, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """The fed-back part of the state with noise of a random scale per example."""
    pos, axes = state["pos"], state["axes"]
    b, j = pos.shape[:2]
    s = rng.uniform(0.0, 1.0, size=(b, 1, 1))
    shift = rng.standard_normal((b, 1, 3)) * 0.5  # a coherent offset of the whole body, plus per joint
    pos = pos + cfg.noise_pos_m * s * (rng.standard_normal(pos.shape) + shift)
    rv = rng.standard_normal((b * j, 3)) * (cfg.noise_rot_rad * np.repeat(s.reshape(b), j))[:, None]
    m = Rotation.from_rotvec(rv).as_matrix().reshape(b, j, 3, 3)
    ax = np.concatenate([np.einsum("bjik,bjk->bji", m, axes[..., 0:3]), np.einsum("bjik,bjk->bji", m, axes[..., 3:6])], axis=-1)
    sword = state["sword"] + cfg.noise_blade_m * s * rng.standard_normal(state["sword"].shape)
    sh = state["sword_hist"] + cfg.noise_blade_m * s[..., None] * rng.standard_normal(state["sword_hist"].shape)
    return {"pos": pos, "axes": ax, "sword": sword, "sword_hist": sh}


def rollout_states(net: DefenceNetwork, data: ClipFrames, cfg: DefenceConfig, rng: np.random.Generator) -> tuple[np.ndarray, dict]:
    """States the model visits in short rollouts from random training frames (batched, numpy).

    Returns (example indices (M,), states): state m is the model's own pose at frame t[m]
    after rolling from the window's ground-truth start; its target is the clip's frame t + 1.
    """
    length = cfg.rollout_len
    ok = np.flatnonzero(data.t + length < data.clip_stop)
    if len(ok) == 0:
        return np.zeros(0, int), {}
    starts = rng.choice(ok, size=min(cfg.rollout_windows, len(ok)), replace=len(ok) < cfg.rollout_windows)
    depth = max(F.HISTORY) + 1
    t0 = data.t[starts]
    ring = np.maximum(t0[:, None] - np.arange(depth - 1, -1, -1)[None, :], data.clip_start[starts][:, None])
    sword_ring = data.sword[ring]  # (W, depth, 2, 3), newest last
    pos, axes, sword = data.pos[t0], data.axes[t0], data.sword[t0]
    back = [depth - 1 - b for b in F.HISTORY]
    idx, states = [], {"pos": [], "axes": [], "sword": [], "sword_hist": []}
    for k in range(length):
        i = starts + k  # example index of frame t0 + k (examples of a clip are consecutive)
        hist = sword_ring[:, back]
        for key, v in (("pos", pos), ("axes", axes), ("sword", sword), ("sword_hist", hist)):
            states[key].append(v)
        idx.append(i)
        t, h = data.t[i], data.hist[i]
        pos, axes, sword = net.next_poses(pos, axes, sword, hist, data.opp[t], data.opp[h])
        sword_ring = np.concatenate([sword_ring[:, 1:], sword[:, None]], axis=1)
    return np.concatenate(idx), {k: np.concatenate(v) for k, v in states.items()}


# --- splits ---------------------------------------------------------------------------------
def defence_split(ds: Dataset, seed: int = 0) -> dict[str, list[str]]:
    """Train and test defence clips: the file's splits when it has them, else 80/20 by clip."""
    # clips a curator marked bad (labeler: attribute flags = ["bad"]) are left out
    infos = {n: ds.info(n) for n in ds.names()}
    defence = [n for n, i in infos.items() if i.get("kind") == "defence" and "bad" not in (i.get("flags") or [])]
    if not defence:
        raise ToucheError(f"{ds.path}: has no defence clips")
    splits = ds.splits()
    if "train" in splits and ("test" in splits or "val" in splits):
        held = set(splits.get("test", [])) | set(splits.get("val", []))
        train = [n for n in defence if n in set(splits["train"])]
        test = [n for n in defence if n in held]
        if train and test:
            return {"train": train, "test": test, "source": "file"}
    keys = sorted(defence)
    order = np.random.default_rng(seed).permutation(len(keys))
    out = assign_fractions([keys[i] for i in order], {"train": 0.8, "test": 0.2})
    if not out["train"] or not out["test"]:
        raise ToucheError(f"{ds.path}: needs at least two defence clips for an 80/20 split (has {len(defence)})")
    return {"train": sorted(out["train"]), "test": sorted(out["test"]), "source": "computed"}


def load_defence(path: str | Path, seed: int = 0) -> tuple[Skeleton, dict[str, list[MocapClip]], dict[str, list[str]]]:
    with Dataset.open(path, kind="mocap") as ds:
        split = defence_split(ds, seed)
        skeleton = ds.skeleton
        clips = {k: [ds.read_clip(n) for n in split[k]] for k in ("train", "test")}
    return skeleton, clips, split


def place_region(cfg: DefenceConfig, tips: np.ndarray) -> np.ndarray:
    if cfg.region_lo is not None:
        return np.asarray(cfg.region_lo, np.float64)
    lo, hi = np.percentile(tips, 2, axis=0), np.percentile(tips, 98, axis=0)
    return (lo + hi) / 2.0 - np.asarray(cfg.region_size) / 2.0

