"""Defence animation synthesis at run time: the grid-blended network in numpy, frame by frame.

The bundle (``defence.safetensors`` + ``defence.json``, written by ``trainers/defence.py``)
holds, for each of the L layers, weights ``W{l}`` (K, in, out) and biases ``b{l}`` (K, out),
one set per grid point, and the feature normalisation (``x_mean``, ``x_std``, ``y_mean``,
``y_std``; a ``residual`` model predicts the change from the current frame, so its raw output
is ``residual_base(x) + y_norm.invert(network(z))``) and the envelope of the training targets (``y_lo``, ``y_hi``: outputs are clamped
to it, a guard against a rare excursion leaving the body's range). For a frame with blending weights ``w`` (K,) at the player's blade tip
(:mod:`touche.runtime.catmull_rom`), layer l computes ``Σ_k w_k (h W_k + b_k)``, which equals
``h (Σ_k w_k W_k) + Σ_k w_k b_k`` (blending the weights) because the layer is linear before its
ReLU; the last layer has no activation.

:class:`DefenceSynthesizer` runs the autonomous loop: each predicted pose is fed back as the
input of the next frame, with the player's blade as the only outside input. The frame
convention is the training one: the pose of frame t and both blades at t, t-3 and t-6 give
the pose of frame t+1.

:func:`blend_poses` mixes the model's pose with an animation clip's (positions crossfaded,
rotations slerped), which the loop uses to switch between defending and attack clips.

Glossary: ``p`` (J, 3) joint positions, ``Q`` (J, 4) global rotations (x, y, z, w), blades
(2, 3) as [tip, hilt], all in character space.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from touche import ToucheError
from touche.data.limits import hint, limit
from touche.features import defence as F
from touche.runtime.bundle import (
    MIN_SCALE,
    BundleError,
    load_model,
    meta_dict,
    meta_float,
    meta_int,
    meta_vector,
    tensor,
)
from touche.runtime.catmull_rom import grid_weights, grid_weights_one
from touche.runtime.kernels import HAVE_NUMBA, blended_layer, blended_layer_numpy, decode_output
from touche.skeleton import Skeleton

MODEL_NAME = "defence"
MODEL_KIND = "defence-grid-mlp"


class CharacterPose:
    """One frame of the character: joint positions, global rotations and blade [tip, hilt].

    Rotations are held as quaternions ``joint_rot`` (J, 4) or as rotated X and Y axes
    ``axes`` (J, 6) (the network's encoding); the other form is computed when first asked for.
    """

    __slots__ = ("_axes", "_rot", "joint_pos", "sword")

    def __init__(self, joint_pos: np.ndarray, joint_rot: np.ndarray | None, sword: np.ndarray, *, axes: np.ndarray | None = None) -> None:
        if joint_rot is None and axes is None:
            raise ValueError("a pose needs joint_rot or axes")
        self.joint_pos = np.asarray(joint_pos, np.float64)
        self.sword = np.asarray(sword, np.float64)
        self._rot = None if joint_rot is None else np.asarray(joint_rot, np.float64)
        self._axes = None if axes is None else np.asarray(axes, np.float64)

    @property
    def joint_rot(self) -> np.ndarray:
        if self._rot is None:
            self._rot = F.axes_to_quaternions(self._axes)
        return self._rot

    @property
    def axes(self) -> np.ndarray:
        if self._axes is None:
            self._axes = F.rotation_axes(self._rot)
        return self._axes

    @classmethod
    def of_clip(cls, clip: Any, frame: int) -> CharacterPose:
        return cls(clip.joint_pos[frame], clip.joint_rot[frame], clip.sword[frame])


class DefenceNetwork:
    """The trained network in numpy: normalise, blend L layers over the grid, de-normalise."""

    compiled: bool = HAVE_NUMBA  # predict_one's hidden layers and the step's decoding through compiled loops (numba)

    def __init__(self, tensors: dict[str, np.ndarray], meta: dict[str, Any], source: str = "bundle") -> None:
        self.meta = meta
        layers = self._checked(tensors, meta, source)
        k = int(np.prod(self.grid_shape))
        self.n_grid = k
        # (in, K·out): one matrix product gives every grid point's layer output at once
        self._cat = [np.ascontiguousarray(W.transpose(1, 0, 2).reshape(W.shape[1], -1)) for W, _ in layers]
        self._bias = [b for _, b in layers]
        self._out = [W.shape[2] for W, _ in layers]
        self._x_mean, self._x_inv = self.x_norm.mean.astype(np.float32), (1.0 / self.x_norm.std).astype(np.float32)
        self._y_mean, self._y_std = self.y_norm.mean, self.y_norm.std
        # predict_one: every layer's biases side by side (K, Σ out), blended in one product
        self._bias_cat = np.ascontiguousarray(np.concatenate(self._bias, axis=1))
        ends = np.cumsum(self._out)
        self._bias_slices = [slice(int(e - n), int(e)) for e, n in zip(ends, self._out)]
        self._region = (self.region_lo.tolist(), self.region_size.tolist())
        # predict_one works in float32 throughout
        self._y_mean32, self._y_std32 = self._y_mean.astype(np.float32), self._y_std.astype(np.float32)
        self._y_lo32, self._y_hi32 = self._y_lo.astype(np.float32), self._y_hi.astype(np.float32)

    def _checked(self, tensors: dict[str, np.ndarray], meta: dict[str, Any], where: str) -> list[tuple[np.ndarray, np.ndarray]]:
        """The layers (W (K, in, out), b (K, out)), every number of ``meta`` checked against the
        tensors before anything is built from them; sets the description's attributes."""
        self.n_joints = meta_int(meta, "n_joints", 1, limit("max_joints"), where)
        self.blade_length = meta_float(meta, "blade_length_m", 1e-3, 10.0, where)
        residual = meta.get("residual", False)
        if not isinstance(residual, (bool, np.bool_)):
            raise BundleError(where, "residual must be true or false")
        self.residual = bool(residual)
        grid = meta_dict(meta, "grid", where)
        shape = grid.get("shape")
        if not (isinstance(shape, list) and len(shape) == 3):
            raise BundleError(where, "grid shape must list 3 integers")
        self.grid_shape = tuple(meta_int({"grid size": n}, "grid size", 1, limit("max_grid_points"), where) for n in shape)
        k = int(np.prod(self.grid_shape))
        if k > limit("max_grid_points"):
            raise BundleError(where, f"a grid of {k:,} points ({hint('max_grid_points')})")
        self.region_lo = meta_vector(grid, "lo", 3, where)
        self.region_size = meta_vector(grid, "size", 3, where, positive=True)
        n_layers = meta_int(meta, "n_layers", 1, limit("max_layers"), where)
        n_in, n_out = F.n_inputs(self.n_joints), F.n_outputs(self.n_joints)
        if meta.get("n_outputs", n_out) != n_out:
            raise BundleError(where, f"n_outputs {meta.get('n_outputs')!r} is not {n_out} for {self.n_joints} joints")
        layers, width, cells = [], n_in, 0
        for i in range(n_layers):
            W = tensors.get(f"W{i}")
            if W is None or W.ndim != 3:
                raise BundleError(where, f"tensor 'W{i}' must be (grid points, inputs, outputs)")
            W = tensor(tensors, f"W{i}", (k, width, n_out if i == n_layers - 1 else W.shape[2]), where)
            width = W.shape[2]
            layers.append((np.asarray(W, np.float32), np.asarray(tensor(tensors, f"b{i}", (k, width), where), np.float32)))
            cells += W.size
        if f"W{n_layers}" in tensors:
            raise BundleError(where, f"the weights hold more layers than n_layers = {n_layers}")
        if cells > limit("max_network_weights"):
            raise BundleError(where, f"{cells:,} weights ({hint('max_network_weights')})")
        self.x_norm = _normalisation(tensors, "x", n_in, where)
        self.y_norm = _normalisation(tensors, "y", n_out, where)
        self._y_lo = np.asarray(tensor(tensors, "y_lo", (n_out,), where) if "y_lo" in tensors else np.full(n_out, -np.inf), np.float64)
        self._y_hi = np.asarray(tensor(tensors, "y_hi", (n_out,), where) if "y_hi" in tensors else np.full(n_out, np.inf), np.float64)
        if np.any(self._y_lo > self._y_hi):
            raise BundleError(where, "the output envelope y_lo..y_hi is empty somewhere")
        return layers

    @classmethod
    def load(cls, run_dir: str | os.PathLike) -> DefenceNetwork:
        """From a run folder's bundle; ``run_dir`` may also be a ``touche train all`` run (``RUN/defence/``)."""
        if not os.path.isfile(os.path.join(run_dir, f"{MODEL_NAME}.json")) and os.path.isfile(os.path.join(run_dir, MODEL_NAME, f"{MODEL_NAME}.json")):
            run_dir = os.path.join(run_dir, MODEL_NAME)  # a train-all run folder
        tensors, meta = load_model(run_dir, MODEL_NAME)
        where = os.path.join(str(run_dir), f"{MODEL_NAME}.json")
        if meta.get("model") != MODEL_KIND:
            raise BundleError(where, f"model is {meta.get('model')!r}, not {MODEL_KIND!r}")
        if meta.get("features_version") != F.FEATURES_VERSION:
            raise BundleError(where, f"features version {meta.get('features_version')!r} is not {F.FEATURES_VERSION}: retrain the model")
        net = cls(tensors, meta, source=where)
        _check_skeleton(meta, net.n_joints, where)  # a bundle carries the skeleton it animates
        return net

    @property
    def skeleton(self) -> Skeleton:
        s = self.meta["skeleton"]
        return Skeleton(s["joints"], s["parents"], np.asarray(s["offsets"]))

    def grid_weights(self, tip: np.ndarray) -> np.ndarray:
        """(..., K) blending weights at the player's blade tip (..., 3)."""
        return grid_weights(tip, self.region_lo, self.region_size, self.grid_shape).astype(np.float32)

    def forward_normalised(self, z: np.ndarray, w: np.ndarray) -> np.ndarray:
        """(B, out) normalised outputs of normalised inputs z (B, in) with grid weights w (B, K)."""
        h = np.asarray(z, np.float32)
        w = np.asarray(w, np.float32)
        last = len(self._cat) - 1
        for i, (cat, b, n_out) in enumerate(zip(self._cat, self._bias, self._out)):
            y = (h @ cat).reshape(h.shape[0], self.n_grid, n_out)  # (B, K, out): every grid point
            h = np.matmul(w[:, None, :], y)[:, 0] + w @ b  # (B, out): blended
            if i < last:
                np.maximum(h, 0.0, out=h)
        return h

    def predict(self, x: np.ndarray, tip: np.ndarray) -> np.ndarray:
        """(B, out) outputs of raw features x (B, in) with the player's tip (B, 3)."""
        x = np.asarray(x, np.float32)
        z = (x - self.x_norm.mean) * self._x_inv
        y = self.y_norm.invert(self.forward_normalised(z, self.grid_weights(tip)))
        if self.residual:
            y = y + F.residual_base(x, self.n_joints)
        return np.clip(y, self._y_lo, self._y_hi)

    def predict_one(self, x: np.ndarray, tip: np.ndarray) -> np.ndarray:
        """(out,) float32 outputs of one frame's raw features (in,): the runtime's fast path.

        The same maths as :meth:`predict` on vectors, without the batch axis's overhead. The
        product is memory bound (the paper's 32 weight sets are 3.8 MB of float32, read every
        frame): the first layer is one BLAS product; the hidden layers, whose inputs are mostly
        0 after the ReLU, read only the rows that meet a non-zero input
        (:func:`touche.runtime.kernels.blended_layer`, compiled unless :attr:`compiled` is off).
        """
        x = np.asarray(x, np.float32)
        h = x - self._x_mean
        h *= self._x_inv
        w = grid_weights_one(tip, *self._region, self.grid_shape, dtype=np.float32)
        wb = w @ self._bias_cat  # Σ_k w_k b_k of every layer
        last = len(self._cat) - 1
        h = blended_layer_numpy(h, w, self._cat[0], wb[self._bias_slices[0]], last > 0, sparse=False)  # one BLAS product
        for i in range(1, last + 1):
            h = blended_layer(h, w, self._cat[i], wb[self._bias_slices[i]], i < last, compiled=self.compiled)
        h *= self._y_std32
        h += self._y_mean32
        if self.residual:
            h += x[: h.shape[0]]
        return np.minimum(np.maximum(h, self._y_lo32, out=h), self._y_hi32, out=h)

    def next_poses(self, p, axes, sword, sword_hist, opp, opp_hist) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Batched next poses (p, axes, sword) from the state of frame t, orientations as X/Y axes.

        See :func:`touche.features.defence.input_features_axes` for the arguments.
        """
        x = F.input_features_axes(p, axes, sword, sword_hist, opp, opp_hist)
        y = self.predict(x, np.asarray(opp)[:, 0, :])
        return F.decode_output_axes(y, self.n_joints, self.blade_length)


def _normalisation(tensors: dict[str, np.ndarray], prefix: str, n: int, where: str) -> F.Normalisation:
    mean = tensor(tensors, f"{prefix}_mean", (n,), where)
    std = tensor(tensors, f"{prefix}_std", (n,), where)
    if not np.all(std >= MIN_SCALE):
        raise BundleError(where, f"tensor '{prefix}_std' must be at least {MIN_SCALE:g} (it divides)")
    return F.Normalisation(np.asarray(mean, np.float32), np.asarray(std, np.float32))


def _check_skeleton(meta: dict[str, Any], n_joints: int, where: str) -> None:
    s = meta.get("skeleton")
    try:
        sk = Skeleton(s["joints"], s["parents"], np.asarray(s["offsets"], np.float64))
    except (KeyError, TypeError, ValueError) as e:
        raise BundleError(where, f"skeleton is not a valid skeleton ({e})") from None
    if sk.n_joints != n_joints or not np.all(np.isfinite(sk.offsets)):
        raise BundleError(where, f"skeleton must hold {n_joints} joints with finite offsets")


class DefenceSynthesizer:
    """The autonomous loop: ``step(player_blade)`` returns the character's next pose."""

    def __init__(self, network: DefenceNetwork, pose: CharacterPose) -> None:
        self.network = network
        self._depth = max(F.HISTORY) + 1
        self._back = tuple(self._depth - 1 - b for b in F.HISTORY)  # list positions of t-3, t-6
        self._x = np.empty(F.n_inputs(network.n_joints))  # the input features, rewritten each frame
        self.reset(pose)

    def reset(self, pose: CharacterPose) -> None:
        """Start again from ``pose``; the blades' history repeats the first frame."""
        self.pose = pose
        # the blades' features (tip, direction) of the last frames, newest last: group 3 of the
        # inputs is read off these instead of being recomputed each frame
        self._sword_f = [F.blade_features_one(pose.sword)] * self._depth
        self._opp_f: list[list[float]] = []

    def set_pose(self, pose: CharacterPose) -> None:
        """Replace the current pose (the pose shown, e.g. blended with a clip) without losing history."""
        self.pose = pose
        self._sword_f[-1] = F.blade_features_one(pose.sword)

    def observe(self, pose: CharacterPose, player_blade: np.ndarray) -> None:
        """Follow a frame the network did not make (a clip shown instead): ``pose`` is the pose
        of the next frame and ``player_blade`` (2, 3) the player's blade of the current one, as
        :meth:`step` would have taken and returned them. Both blades' histories move on, so the
        network can take over from a clip with the true recent motion of both blades."""
        of = F.blade_features_one(np.asarray(player_blade, np.float64).reshape(2, 3))
        self._opp_f = [of] * self._depth if not self._opp_f else self._opp_f[1:] + [of]
        self.pose = pose
        self._sword_f = self._sword_f[1:] + [F.blade_features_one(pose.sword)]

    def step(self, player_blade: np.ndarray) -> CharacterPose:
        """Feed the player's blade (2, 3) of the current frame; returns the pose of the next frame."""
        opp = np.asarray(player_blade, np.float64).reshape(2, 3)
        of = F.blade_features_one(opp)
        if not self._opp_f:
            self._opp_f = [of] * self._depth
        else:
            self._opp_f = self._opp_f[1:] + [of]
        i3, i6 = self._back
        sf, ofs = self._sword_f, self._opp_f
        hist = sf[i3] + sf[i6] + ofs[i3] + ofs[i6]
        pose = self.pose
        x = F.input_features_one(pose.joint_pos, pose.axes, pose.sword, opp, hist, self._x, sword_f=sf[-1], opp_f=of)
        net = self.network
        p, axes, sword = decode_output(net.predict_one(x, opp[0]), net.n_joints, net.blade_length, compiled=net.compiled)
        self.pose = CharacterPose(p, None, sword, axes=axes)
        self._sword_f = sf[1:] + [F.blade_features_one(sword)]
        return self.pose


def rollout(network: DefenceNetwork, first: CharacterPose, player_blades: np.ndarray) -> dict[str, np.ndarray]:
    """Roll the model out from ``first`` fed only the player's blades (N, 2, 3).

    Returns ``joint_pos`` (N, J, 3), ``joint_rot`` (N, J, 4), ``sword`` (N, 2, 3); frame 0 is
    ``first``, frame t+1 the model's answer to the state of frame t.
    """
    player_blades = np.asarray(player_blades, np.float64)
    n, j = len(player_blades), network.n_joints
    out = {"joint_pos": np.zeros((n, j, 3)), "joint_rot": np.zeros((n, j, 4)), "sword": np.zeros((n, 2, 3))}
    if n == 0:
        return out
    synth = DefenceSynthesizer(network, first)
    out["joint_pos"][0], out["joint_rot"][0], out["sword"][0] = first.joint_pos, first.joint_rot, first.sword
    for t in range(n - 1):
        pose = synth.step(player_blades[t])
        out["joint_pos"][t + 1], out["joint_rot"][t + 1], out["sword"][t + 1] = pose.joint_pos, pose.joint_rot, pose.sword
    return out


# --- blending with animation clips ----------------------------------------------------------
def blend_poses(a: CharacterPose, b: CharacterPose, weight: float) -> CharacterPose:
    """``a`` at weight 0, ``b`` at weight 1: positions crossfaded, rotations slerped per joint."""
    w = float(np.clip(weight, 0.0, 1.0))
    if a.joint_pos.shape != b.joint_pos.shape:
        raise ToucheError(f"cannot blend poses of {a.joint_pos.shape[0]} and {b.joint_pos.shape[0]} joints")
    ra, rb = Rotation.from_quat(np.asarray(a.joint_rot)), Rotation.from_quat(np.asarray(b.joint_rot))
    rel = (rb * ra.inv()).as_rotvec()  # the shortest arc from a to b, per joint
    q = (Rotation.from_rotvec(w * rel) * ra).as_quat()
    lerp = lambda x, y: (1.0 - w) * np.asarray(x, np.float64) + w * np.asarray(y, np.float64)  # noqa: E731
    return CharacterPose(lerp(a.joint_pos, b.joint_pos), q, lerp(a.sword, b.sword))


def fade_weight(elapsed_s: float, duration_s: float) -> float:
    """Smooth 0 → 1 ramp (smoothstep) over ``duration_s``: the weight of the incoming motion."""
    if duration_s <= 0:
        return 1.0
    x = float(np.clip(elapsed_s / duration_s, 0.0, 1.0))
    return x * x * (3.0 - 2.0 * x)
