"""The defence model: one network architecture, one set of weights per grid point, trained.

Paper ("Animation Synthesis"): a fixed architecture (two dense hidden layers of 55 ReLU units,
dropout 0.3) with one parameterisation per point of a 4 × 4 × 2 grid over a 120 × 200 × 70 cm
interaction region; each frame blends the parameterisations by tensor-product Catmull-Rom
interpolation at the player's blade tip (clamped to the region). Adam, learning rate 1e-4,
batches of 32, 300,000 steps, a regularisation factor of 100, loss = sum of squared
differences of the normalised output vector.

The output is the next frame's pose (with ``residual``: predicted as a change from the current
frame, read off the first input columns), clamped to the envelope of the training targets.
Layer outputs are blended instead of
weights: ``Σ_k w_k (h W_k + b_k) = h (Σ_k w_k W_k) +
Σ_k w_k b_k``, as each layer is linear before its ReLU. ``touche.runtime.synthesis`` runs the
same maths in numpy; ``trainers/defence_export.py`` puts it (blending included) into ONNX.

Training for feedback (the pose is fed back at run time): both

* **noise on the fed-back pose**: the character's joint positions, joint rotations and blade
  (also its blade 3 and 6 frames back) are perturbed before the features are computed, with a
  random scale per example, while the target stays the clean next frame; and
* **short rollouts** (DAgger-style): every ``rollout_every`` steps the current model is rolled
  out for ``rollout_len`` frames from random training frames (numpy runtime, no gradient); the
  states it visits, paired with the ground-truth next frames, make ``rollout_share`` of each
  batch, so the model learns to come back from its own drift.

Glossary: B batch, K grid points, F inputs, O outputs, J joints.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from scipy.spatial.transform import Rotation
from torch import nn

from touche import ToucheError
from touche.data import Dataset, MocapClip
from touche.data.store import assign_fractions
from touche.features import defence as F
from touche.runtime.bundle import save_model, write_json
from touche.runtime.synthesis import MODEL_KIND, MODEL_NAME, DefenceNetwork
from touche.skeleton import Skeleton
from trainers.loop import RunDir, train_loop

PAPER_REGION_M = (1.2, 2.0, 0.7)  # width (X), height (Y), depth (Z)
_RESUMABLE = ("steps", "eval_every", "checkpoint_every")


@dataclass
class DefenceConfig:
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

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> DefenceConfig:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ToucheError(f"unknown defence config keys: {', '.join(unknown)}")
        d = dict(d)
        for k in ("grid", "region_size", "region_lo", "hidden"):
            if d.get(k) is not None:
                d[k] = tuple(d[k])
        return cls(**d)


PRESETS: dict[str, DefenceConfig] = {
    # the paper's settings (lr 1e-4, batch 32, 300k steps, regularisation 100)
    "paper": DefenceConfig(preset="paper", rollout_every=5000, rollout_windows=64),
    # minutes on two busy cores: larger rate and batch, decayed, far fewer steps
    "quick": DefenceConfig(
        preset="quick",
        lr=2e-3,
        lr_final=1e-4,
        batch=64,
        steps=3500,
        reg=10.0,
        rollout_every=200,
        rollout_len=60,
        rollout_windows=96,
        eval_every=500,
        checkpoint_every=500,
    ),
    # a few steps on a tiny fixture (tests)
    "smoke": DefenceConfig(
        preset="smoke", grid=(2, 2, 2), hidden=(32, 32), lr=3e-3, batch=64, steps=20, reg=1.0,
        rollout_every=10, rollout_len=8, rollout_windows=8, eval_every=10, checkpoint_every=10,
    ),
}


# --- Catmull-Rom in torch (same formula as touche.runtime.catmull_rom) -----------------------
def _kernel(d: torch.Tensor) -> torch.Tensor:
    a = d.abs()
    inner = 1.5 * a**3 - 2.5 * a**2 + 1.0
    outer = -0.5 * a**3 + 2.5 * a**2 - 4.0 * a + 2.0
    return torch.where(a < 1.0, inner, torch.where(a < 2.0, outer, torch.zeros_like(a)))


def _axis_weights(u: torch.Tensor, n: int) -> torch.Tensor:
    """(B, n) weights of one axis at clamped grid coordinates u (B,)."""
    j = torch.arange(n, dtype=u.dtype, device=u.device)
    w = _kernel(u[:, None] - j[None, :])
    first = torch.zeros(n, dtype=u.dtype, device=u.device)
    first[0] = 1.0
    last = torch.zeros(n, dtype=u.dtype, device=u.device)
    last[n - 1] = 1.0
    return w + _kernel(u + 1.0)[:, None] * first + _kernel(u - float(n))[:, None] * last


class GridBlendedMLP(nn.Module):
    """K parameterisations of one MLP, blended per example at the player's blade tip."""

    def __init__(
        self,
        n_in: int,
        n_out: int,
        hidden: tuple[int, ...],
        grid: tuple[int, int, int],
        region_lo: np.ndarray,
        region_size: np.ndarray,
        dropout: float = 0.0,
        seed: int = 0,
        blade_length: float = 1.0,
        residual: bool = False,
    ) -> None:
        super().__init__()
        self.blade_length = float(blade_length)
        self.residual = bool(residual)
        self.grid = tuple(int(n) for n in grid)
        self.n_grid = int(np.prod(self.grid))
        self.dims = [int(n_in), *(int(h) for h in hidden), int(n_out)]
        self.dropout = float(dropout)
        gen = torch.Generator().manual_seed(seed)
        for i, (a, b) in enumerate(zip(self.dims[:-1], self.dims[1:])):
            # every grid point starts from the same weights and specialises with training
            # the last layer starts small: the model starts close to "the pose stays as it is"
            w0 = torch.randn(a, b, generator=gen) * math.sqrt(2.0 / a) * (1.0 if i < len(self.dims) - 2 else 0.1)
            self.register_parameter(f"W{i}", nn.Parameter(w0.expand(self.n_grid, a, b).clone()))
            self.register_parameter(f"b{i}", nn.Parameter(torch.zeros(self.n_grid, b)))
        self.register_buffer("region_lo", torch.as_tensor(np.asarray(region_lo), dtype=torch.float32))
        self.register_buffer("region_size", torch.as_tensor(np.asarray(region_size), dtype=torch.float32))
        self.register_buffer("grid_max", torch.tensor([n - 1.0 for n in self.grid]), persistent=False)
        self.register_buffer("x_mean", torch.zeros(n_in))
        self.register_buffer("x_std", torch.ones(n_in))
        self.register_buffer("y_mean", torch.zeros(n_out))
        self.register_buffer("y_std", torch.ones(n_out))
        # the envelope of the training targets (with a margin): raw outputs are clamped to it
        self.register_buffer("y_lo", torch.full((n_out,), -1e3))
        self.register_buffer("y_hi", torch.full((n_out,), 1e3))

    @property
    def n_layers(self) -> int:
        return len(self.dims) - 1

    def weights(self) -> list[tuple[torch.Tensor, torch.Tensor]]:
        return [(getattr(self, f"W{i}"), getattr(self, f"b{i}")) for i in range(self.n_layers)]

    def grid_weights(self, tip: torch.Tensor) -> torch.Tensor:
        """(B, K) tensor-product Catmull-Rom weights at the tips (B, 3), clamped to the region."""
        n1 = self.grid_max
        u = (tip - self.region_lo) / self.region_size * n1
        u = torch.minimum(torch.maximum(u, torch.zeros_like(u)), n1)
        wx = _axis_weights(u[:, 0], self.grid[0])
        wy = _axis_weights(u[:, 1], self.grid[1])
        wz = _axis_weights(u[:, 2], self.grid[2])
        w = wx[:, :, None, None] * wy[:, None, :, None] * wz[:, None, None, :]
        return w.reshape(tip.shape[0], self.n_grid)

    def forward_normalised(self, z: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        """(B, O) normalised outputs of normalised inputs z (B, F) and grid weights w (B, K)."""
        h = z
        for i, (W, b) in enumerate(self.weights()):
            if i > 0 and self.dropout > 0:
                h = nn.functional.dropout(h, self.dropout, self.training)
            k, n_in, n_out = W.shape
            y = (h @ W.permute(1, 0, 2).reshape(n_in, k * n_out)).reshape(-1, k, n_out) + b  # (B, K, out)
            h = torch.bmm(w[:, None, :], y)[:, 0]  # (B, out): blended over the grid
            if i < self.n_layers - 1:
                h = torch.relu(h)
        return h

    def forward(self, x: torch.Tensor, tip: torch.Tensor) -> torch.Tensor:
        """(B, O) raw outputs of raw features x (B, F) and the player's blade tips (B, 3).

        A residual model predicts the change from the current frame, whose encoding is the
        first O input columns (``features.defence.residual_base``).
        """
        z = (x - self.x_mean) / self.x_std
        y = self.forward_normalised(z, self.grid_weights(tip)) * self.y_std + self.y_mean
        if self.residual:
            y = y + x[:, : self.dims[-1]]
        return torch.minimum(torch.maximum(y, self.y_lo), self.y_hi)

    def set_normalisation(self, x_norm: F.Normalisation, y_norm: F.Normalisation) -> None:
        for name, v in (("x_mean", x_norm.mean), ("x_std", x_norm.std), ("y_mean", y_norm.mean), ("y_std", y_norm.std)):
            getattr(self, name).copy_(torch.as_tensor(np.asarray(v), dtype=torch.float32))

    def set_envelope(self, y: np.ndarray, margin: float = 0.1) -> None:
        """Clamp outputs to the targets' range widened by ``margin`` of it (and 2 cm)."""
        lo, hi = np.min(y, axis=0), np.max(y, axis=0)
        pad = margin * (hi - lo) + 0.02
        self.y_lo.copy_(torch.as_tensor(lo - pad, dtype=torch.float32))
        self.y_hi.copy_(torch.as_tensor(hi + pad, dtype=torch.float32))

    def penalties(self, reg: float, grid_reg: float) -> torch.Tensor:
        total = torch.zeros(())
        for W, _ in self.weights():
            if reg:
                total = total + reg * W.pow(2).mean()
            if grid_reg and self.n_grid > 1:
                total = total + grid_reg * (W - W.mean(0, keepdim=True)).pow(2).mean() * W.shape[1]
        return total

    # --- the bundle ----------------------------------------------------------------------
    def tensors(self) -> dict[str, np.ndarray]:
        out = {}
        for i, (W, b) in enumerate(self.weights()):
            out[f"W{i}"] = W.detach().cpu().numpy().astype(np.float32)
            out[f"b{i}"] = b.detach().cpu().numpy().astype(np.float32)
        for k in ("x_mean", "x_std", "y_mean", "y_std", "y_lo", "y_hi"):
            out[k] = getattr(self, k).detach().cpu().numpy().astype(np.float32)
        return out

    def meta(self, skeleton: Skeleton, extra: dict[str, Any] | None = None) -> dict[str, Any]:
        return {
            "model": MODEL_KIND,
            "features_version": F.FEATURES_VERSION,
            "n_joints": skeleton.n_joints,
            "blade_length_m": self.blade_length,
            "residual": self.residual,
            "output": (
                "next pose = current pose (the first n_outputs input columns) + de-normalised network output"
                if self.residual
                else "next pose = de-normalised network output"
            )
            + ", clamped to [y_lo, y_hi]",
            "skeleton": {"joints": list(skeleton.joints), "parents": list(skeleton.parents), "offsets": skeleton.offsets.tolist()},
            "fps": 30.0,
            "history": list(F.HISTORY),
            "grid": {
                "shape": list(self.grid),
                "lo": self.region_lo.tolist(),
                "size": self.region_size.tolist(),
                "interpolation": "catmull-rom, tensor product, clamped to the region, end points repeated",
            },
            "layers": self.dims,
            "n_layers": self.n_layers,
            "activation": "relu",
            "n_inputs": self.dims[0],
            "n_outputs": self.dims[-1],
            "input_groups": F.input_groups(skeleton.n_joints),
            **(extra or {}),
        }

    def to_numpy(self, skeleton: Skeleton) -> DefenceNetwork:
        return DefenceNetwork(self.tensors(), self.meta(skeleton), source="model in training")


def build_model(cfg: DefenceConfig, n_joints: int, region_lo: np.ndarray, blade_length: float = 1.0) -> GridBlendedMLP:
    return GridBlendedMLP(
        F.n_inputs(n_joints), F.n_outputs(n_joints), cfg.hidden, cfg.grid, region_lo, np.asarray(cfg.region_size),
        cfg.dropout, cfg.seed, blade_length, cfg.residual,
    )


# --- data -----------------------------------------------------------------------------------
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


# --- training -------------------------------------------------------------------------------
def train(
    mocap: str | Path,
    out: str | Path,
    cfg: DefenceConfig,
    *,
    progress: bool = True,
    export_onnx: bool = True,
    threads: int | None = None,
) -> dict[str, Any]:
    """Train on the defence clips of ``mocap`` into the run folder ``out``; writes the bundle."""
    if threads:
        torch.set_num_threads(max(1, int(threads)))
    torch.manual_seed(cfg.seed)
    run = RunDir(out)
    skeleton, clips, split = load_defence(mocap, cfg.seed)
    if run.has_checkpoint():  # resuming: the same settings, except that it may run for longer
        saved = {k: v for k, v in run.checkpoint_meta().get("config", {}).items() if k not in _RESUMABLE}
        now = {k: v for k, v in json.loads(json.dumps(cfg.to_dict())).items() if k not in _RESUMABLE}
        if saved and saved != now:
            diff = sorted(k for k in set(saved) | set(now) if saved.get(k) != now.get(k))
            raise ToucheError(f"{run.path}: holds a run with other settings ({', '.join(diff)}); use a new --out or the same settings")
    train_data, test_data = ClipFrames.of(clips["train"]), ClipFrames.of(clips["test"])
    all_train = np.arange(len(train_data))
    x_clean = train_data.features_of(all_train, train_data.state(all_train))
    x_norm = F.Normalisation.fit(x_clean)
    y_train = train_data.targets(all_train)
    n_out = y_train.shape[1]
    y_norm = F.Normalisation.fit(y_train)
    if cfg.residual:
        # centred on the mean change from the current frame but scaled like the targets
        # themselves: scaled by the tiny frame-to-frame changes, the fed-back noise dominates
        y_norm = F.Normalisation((y_train - x_clean[:, :n_out]).mean(axis=0).astype(np.float32), y_norm.std)
    base = (lambda x: x[:, :n_out]) if cfg.residual else (lambda x: 0.0)
    region_lo = place_region(cfg, train_data.tips(all_train))
    blade_length = float(np.median(np.linalg.norm(train_data.sword[:, 0] - train_data.sword[:, 1], axis=-1)))
    model = build_model(cfg, skeleton.n_joints, region_lo, blade_length)
    model.set_normalisation(x_norm, y_norm)
    model.set_envelope(y_train)
    write_json(
        run.path / "config.json",
        {"model": MODEL_NAME, "mocap": str(mocap), "config": cfg.to_dict(), "split": split,
         "train_frames": int(train_data.pos.shape[0]), "test_frames": int(test_data.pos.shape[0])},
    )
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    buffer: dict[str, Any] = {"idx": np.zeros(0, int), "states": {}, "made_at": -1}
    n_roll = int(round(cfg.batch * cfg.rollout_share)) if cfg.rollout_every else 0

    def next_batch(step: int):
        rng = np.random.default_rng([cfg.seed, step])
        if cfg.lr_final is not None:  # called once per step, before its optimiser step
            for g in opt.param_groups:
                g["lr"] = _cosine(cfg.lr, cfg.lr_final, step, cfg.steps)
        if cfg.rollout_every and (step % cfg.rollout_every == 0 or buffer["made_at"] < 0):
            model.eval()
            with torch.no_grad():
                net = model.to_numpy(skeleton)
            buffer["idx"], buffer["states"] = rollout_states(net, train_data, cfg, rng)
            buffer["made_at"] = step
        n_gt = cfg.batch - (n_roll if len(buffer["idx"]) else 0)
        i = rng.integers(0, len(train_data), size=n_gt)
        x = train_data.features_of(i, perturb(train_data.state(i), cfg, rng))
        y, tips = train_data.targets(i), train_data.tips(i)
        if n_gt < cfg.batch:
            j = rng.integers(0, len(buffer["idx"]), size=cfg.batch - n_gt)
            ei = buffer["idx"][j]
            st = {k: v[j] for k, v in buffer["states"].items()}
            x = np.concatenate([x, train_data.features_of(ei, st)])
            y = np.concatenate([y, train_data.targets(ei)])
            tips = np.concatenate([tips, train_data.tips(ei)])
        z = torch.as_tensor(x_norm.apply(x), dtype=torch.float32)
        yz = torch.as_tensor(y_norm.apply(y - base(x)), dtype=torch.float32)
        return z, torch.as_tensor(tips, dtype=torch.float32), yz

    def loss_fn(m: GridBlendedMLP, batch):
        z, tips, yz = batch
        pred = m.forward_normalised(z, m.grid_weights(tips))
        sse = (pred - yz).pow(2).sum(1).mean()
        pen = m.penalties(cfg.reg, cfg.grid_reg)
        return sse + pen, {"sse": float(sse.detach()), "penalty": float(pen.detach())}

    val_idx = np.random.default_rng(cfg.seed + 1).permutation(len(test_data))[:2000]
    xv = test_data.features_of(val_idx, test_data.state(val_idx))
    zv = torch.as_tensor(x_norm.apply(xv), dtype=torch.float32)
    yv = torch.as_tensor(y_norm.apply(test_data.targets(val_idx) - base(xv)), dtype=torch.float32)
    tv = torch.as_tensor(test_data.tips(val_idx), dtype=torch.float32)

    def evaluate(m: GridBlendedMLP) -> dict[str, float]:
        sse = (m.forward_normalised(zv, m.grid_weights(tv)) - yv).pow(2).sum(1).mean()
        return {"sse": float(sse), **short_rollout_scores(m.to_numpy(skeleton), skeleton, clips["test"])}

    result = train_loop(
        model, opt, steps=cfg.steps, next_batch=next_batch, loss_fn=loss_fn, run=run, config=cfg.to_dict(),
        evaluate=evaluate, eval_every=cfg.eval_every, checkpoint_every=cfg.checkpoint_every, desc="defence",
        progress=progress,
    )
    save_bundle(model, skeleton, run.path, cfg, split)
    if export_onnx:
        from trainers.defence_export import export_onnx as _export

        _export(model, run.path)
    return result


def _cosine(lr0: float, lr1: float, step: int, steps: int) -> float:
    x = min(max(step / max(steps, 1), 0.0), 1.0)
    return lr1 + 0.5 * (lr0 - lr1) * (1.0 + math.cos(math.pi * x))


def save_bundle(model: GridBlendedMLP, skeleton: Skeleton, run_dir: Path, cfg: DefenceConfig, split: dict) -> Path:
    return save_model(run_dir, MODEL_NAME, model.tensors(), model.meta(skeleton, {"config": cfg.to_dict(), "split": split}))


def short_rollout_scores(net: DefenceNetwork, skeleton: Skeleton, clips: list[MocapClip], frames: int = 90, n_clips: int = 8) -> dict[str, float]:
    """Mean pose difference of 3-second rollouts on a few held-out clips (validation)."""
    from touche.runtime.pose_difference import pose_difference
    from touche.runtime.synthesis import CharacterPose, rollout

    d = []
    for c in clips[:n_clips]:
        n = min(frames, c.n_frames)
        r = rollout(net, CharacterPose.of_clip(c, 0), c.opponent_sword[:n])
        d.append(pose_difference(skeleton, r["joint_pos"][1:], r["sword"][1:], c.joint_pos[1:n], c.sword[1:n]))
    return {"rollout_pose_difference": float(np.mean(np.concatenate(d)))} if d else {}


def load_trained(run_dir: str | Path) -> GridBlendedMLP:
    """The torch model of a run's bundle (for export and parity checks)."""
    from touche.runtime.bundle import load_model

    tensors, meta = load_model(run_dir, MODEL_NAME)
    cfg = meta.get("config", {})
    dims = meta["layers"]
    model = GridBlendedMLP(dims[0], dims[-1], tuple(dims[1:-1]), tuple(meta["grid"]["shape"]),
                           np.asarray(meta["grid"]["lo"]), np.asarray(meta["grid"]["size"]), float(cfg.get("dropout", 0.0)),
                           blade_length=float(meta["blade_length_m"]), residual=bool(meta.get("residual", False)))
    state = {k: torch.as_tensor(v) for k, v in tensors.items()}
    state["region_lo"], state["region_size"] = model.region_lo, model.region_size
    model.load_state_dict(state)
    model.eval()
    return model


def summary_line(result: dict[str, Any]) -> str:
    return json.dumps({"step": result.get("step"), **result.get("last", {}), **{f"val_{k}": v for k, v in result.get("val", {}).items()}})
