"""Features of the defence model: the one definition used by training and by the runtime.

Paper ("Animation Synthesis"): the input of frame ``t`` is exactly these five groups, in order:

1. every joint's position relative to the root (character space: the root is the origin on the
   floor between the feet) and its orientation as two unit vectors, the rotated X and Y axes
   (J × 9);
2. both blades' tip position and blade direction (hilt to tip; the roll is ignored), the
   character's first (2 × 6);
3. the same for both blades 3 and 6 frames earlier (2 × 2 × 6: character t-3, t-6, opponent
   t-3, t-6); before a clip's first frame the first frame is repeated;
4. the closest points between the two blades (character's, then opponent's) and their
   distance (7);
5. yaw and pitch of the opponent's tip seen from the character's centre of gravity (the mean
   of the joint positions), in character space, yaw 0 straight ahead (+Z) (2).

The output is the next frame's pose: joint positions (J × 3, character space), orientations
as rotated X and Y axes (J × 6) and the character's blade as tip position and direction (6; the
hilt is ``tip - blade_length · direction``, the blade being rigid). It is laid out exactly like
the first J × 9 + 6 input columns (the current pose and blade), so that a model can predict it
as a change from the current frame (``residual_base``).

Glossary: ``p`` (..., J, 3) joint positions, ``Q`` (..., J, 4) global joint rotations (x, y, z,
w), ``blade`` (..., 2, 3) as [tip, hilt]; ``hist`` (..., 2, 2, 3) the blade 3 and 6 frames
earlier. Everything is vectorised over leading axes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from touche.geometry import blade_direction, closest_points_segment_pair, closest_points_segments, yaw_pitch_towards

FEATURES_VERSION = 2
HISTORY = (3, 6)  # frames back of group 3
EPS = 1e-9  # floor of a vector length before dividing (axes, blade direction)
_GEOMETRY_EPS = 1e-12  # touche.geometry's floor, used by blade_direction


def n_inputs(n_joints: int) -> int:
    return n_joints * 9 + 12 + 24 + 7 + 2


def n_outputs(n_joints: int) -> int:
    return n_joints * 9 + 6


def input_groups(n_joints: int) -> dict[str, tuple[int, int]]:
    """Column ranges [start, stop) of the five input groups."""
    sizes = {"pose": n_joints * 9, "blades": 12, "trajectory": 24, "closest": 7, "view": 2}
    out, i = {}, 0
    for k, n in sizes.items():
        out[k] = (i, i + n)
        i += n
    return out


# --- pieces ---------------------------------------------------------------------------------
def rotation_axes(Q: np.ndarray) -> np.ndarray:
    """(..., 6) rotated X and Y axes of quaternions (..., 4)."""
    Q = np.asarray(Q, dtype=np.float64)
    m = Rotation.from_quat(Q.reshape(-1, 4)).as_matrix()  # (M, 3, 3), columns = rotated axes
    return np.concatenate([m[:, :, 0], m[:, :, 1]], axis=-1).reshape(Q.shape[:-1] + (6,))


def orthonormal_axes(axes: np.ndarray) -> np.ndarray:
    """(..., 6) X and Y axes made unit and orthogonal (Gram-Schmidt, X kept)."""
    axes = np.asarray(axes, dtype=np.float64)
    x = axes[..., 0:3]
    x = x / np.maximum(np.sqrt(np.sum(x * x, axis=-1, keepdims=True)), EPS)
    y = axes[..., 3:6]
    y = y - np.sum(x * y, axis=-1, keepdims=True) * x
    y = y / np.maximum(np.sqrt(np.sum(y * y, axis=-1, keepdims=True)), EPS)
    return np.concatenate([x, y], axis=-1)


def axes_to_quaternions(axes: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions from (..., 6) approximate X and Y axes (Gram-Schmidt)."""
    axes = orthonormal_axes(axes)
    x, y = axes[..., 0:3], axes[..., 3:6]
    m = np.stack([x, y, np.cross(x, y)], axis=-1)  # columns
    q = Rotation.from_matrix(m.reshape(-1, 3, 3)).as_quat()
    return q.reshape(axes.shape[:-1] + (4,))


def blade_features(blade: np.ndarray) -> np.ndarray:
    """(..., 6) tip position and unit direction of (..., 2, 3) [tip, hilt] blades."""
    blade = np.asarray(blade, dtype=np.float64)
    return np.concatenate([blade[..., 0, :], blade_direction(blade)], axis=-1)


def centre_of_gravity(p: np.ndarray) -> np.ndarray:
    """(..., 3) the character's centre of gravity, taken as the mean of its joint positions."""
    return np.asarray(p, dtype=np.float64).mean(axis=-2)


def input_features(
    p: np.ndarray,
    Q: np.ndarray,
    sword: np.ndarray,
    sword_hist: np.ndarray,
    opp: np.ndarray,
    opp_hist: np.ndarray,
) -> np.ndarray:
    """(..., F) input features (the five groups) of a frame; see the module docstring."""
    return input_features_axes(p, rotation_axes(Q), sword, sword_hist, opp, opp_hist)


def input_features_axes(p, axes, sword, sword_hist, opp, opp_hist) -> np.ndarray:
    """:func:`input_features` with the orientations given as (..., J, 6) X and Y axes."""
    p = np.asarray(p, dtype=np.float64)
    lead = p.shape[:-2]
    pose = np.concatenate([p, np.asarray(axes, dtype=np.float64)], axis=-1).reshape(lead + (-1,))
    sword, opp = np.asarray(sword, dtype=np.float64), np.asarray(opp, dtype=np.float64)
    # all six blades in one call: now (character, opponent), then character t-3, t-6, opponent t-3, t-6
    every = np.concatenate([sword[..., None, :, :], opp[..., None, :, :], sword_hist, opp_hist], axis=-3)
    bf = blade_features(every)  # (..., 6, 6)
    blades = bf[..., 0:2, :].reshape(lead + (12,))
    traj = bf[..., 2:6, :].reshape(lead + (24,))
    c1, c2, dist = closest_points_segments(sword[..., 0, :], sword[..., 1, :], opp[..., 0, :], opp[..., 1, :])
    closest = np.concatenate([c1, c2, dist[..., None]], axis=-1)
    view = yaw_pitch_towards(centre_of_gravity(p), opp[..., 0, :])
    return np.concatenate([pose, blades, traj, closest, view], axis=-1)


def output_vector(p: np.ndarray, Q: np.ndarray, sword: np.ndarray) -> np.ndarray:
    """(..., J·9 + 6) target encoding of a pose: positions, X/Y axes, blade tip and direction."""
    return output_vector_axes(p, rotation_axes(Q), sword)


def output_vector_axes(p: np.ndarray, axes: np.ndarray, sword: np.ndarray) -> np.ndarray:
    """:func:`output_vector` with the orientations given as (..., J, 6) X and Y axes."""
    p = np.asarray(p, dtype=np.float64)
    lead = p.shape[:-2]
    pose = np.concatenate([p, np.asarray(axes, dtype=np.float64)], axis=-1).reshape(lead + (-1,))
    return np.concatenate([pose, blade_features(sword)], axis=-1)


def residual_base(x: np.ndarray, n_joints: int) -> np.ndarray:
    """(..., J·9 + 6) the current frame's output encoding, read off the input features."""
    return np.asarray(x)[..., : n_outputs(n_joints)]


def decode_output(y: np.ndarray, n_joints: int, blade_length: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pose (p (..., J, 3), Q (..., J, 4), sword (..., 2, 3)) of output vectors (..., J·9 + 6)."""
    p, axes, sword = decode_output_axes(y, n_joints, blade_length)
    return p, axes_to_quaternions(axes), sword


def decode_output_axes(y: np.ndarray, n_joints: int, blade_length: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`decode_output` with orientations as orthonormal (..., J, 6) X and Y axes."""
    y = np.asarray(y, dtype=np.float64)
    lead = y.shape[:-1]
    joints = y[..., : n_joints * 9].reshape(lead + (n_joints, 9))
    tip, d = y[..., n_joints * 9 : n_joints * 9 + 3], y[..., n_joints * 9 + 3 : n_joints * 9 + 6]
    d = d / np.maximum(np.sqrt(np.sum(d * d, axis=-1, keepdims=True)), EPS)
    sword = np.stack([tip, tip - float(blade_length) * d], axis=-2)
    return joints[..., 0:3], orthonormal_axes(joints[..., 3:9]), sword


# --- one frame, fast: the runtime's per-frame path ------------------------------------------
# The same maths as the batch functions above, on one frame with few numpy calls (the batch
# functions cost tens of µs per call in overhead alone). Tests check they equal the batch ones.
def blade_features_one(blade) -> list[float]:
    """:func:`blade_features` of one (2, 3) [tip, hilt] blade, as 6 floats."""
    (tx, ty, tz), (hx, hy, hz) = np.asarray(blade, dtype=np.float64).tolist()
    dx, dy, dz = tx - hx, ty - hy, tz - hz
    n = max(math.sqrt(dx * dx + dy * dy + dz * dz), _GEOMETRY_EPS)
    return [tx, ty, tz, dx / n, dy / n, dz / n]


def input_features_one(p, axes, sword, opp, hist, out: np.ndarray | None = None, *, sword_f=None, opp_f=None) -> np.ndarray:
    """(F,) :func:`input_features_axes` of one frame.

    ``p`` (J, 3), ``axes`` (J, 6), ``sword`` and ``opp`` (2, 3) as there; ``hist`` the 24
    blade features of group 3 (character t-3, t-6, opponent t-3, t-6, each
    :func:`blade_features_one` of that blade), which a caller keeps from earlier frames
    instead of recomputing. ``sword_f``/``opp_f`` are the current blades' features when the
    caller has them already. Writes into ``out`` (F,) float64 when given.
    """
    p = np.asarray(p, dtype=np.float64)
    nj = p.shape[0]
    if out is None:
        out = np.empty(n_inputs(nj))
    pose = out[: nj * 9].reshape(nj, 9)
    pose[:, 0:3] = p
    pose[:, 3:9] = axes
    sword, opp = np.asarray(sword, dtype=np.float64), np.asarray(opp, dtype=np.float64)
    sf = blade_features_one(sword) if sword_f is None else list(sword_f)
    of = blade_features_one(opp) if opp_f is None else list(opp_f)
    (s_tip, s_hilt), (o_tip, o_hilt) = sword.tolist(), opp.tolist()
    c1, c2, dist = closest_points_segment_pair(s_tip, s_hilt, o_tip, o_hilt)
    cx, cy, cz = (np.add.reduce(p, axis=0) / nj).tolist()  # centre_of_gravity (its mean, without the wrapper)
    dx, dy, dz = o_tip[0] - cx, o_tip[1] - cy, o_tip[2] - cz  # yaw_pitch_towards, world frame
    view = [math.atan2(dx, dz), math.atan2(dy, math.hypot(dx, dz))]
    out[nj * 9 :] = sf + of + list(hist) + c1 + c2 + [dist] + view
    return out


def decode_output_one(y, n_joints: int, blade_length: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`decode_output_axes` of one output vector (J·9 + 6,), with few numpy calls."""
    y = np.asarray(y, dtype=np.float64)
    joints = y[: n_joints * 9].reshape(n_joints, 3, 3)  # position, X axis, Y axis
    p = joints[:, 0].copy()
    # orthonormal_axes: Gram-Schmidt, X kept
    axes = joints[:, 1:].reshape(n_joints, 6).copy()
    x, yv = axes[:, :3], axes[:, 3:]
    x /= np.maximum(np.sqrt(np.einsum("ij,ij->i", x, x)), EPS)[:, None]
    yv -= np.einsum("ij,ij->i", x, yv)[:, None] * x
    yv /= np.maximum(np.sqrt(np.einsum("ij,ij->i", yv, yv)), EPS)[:, None]
    tx, ty, tz, dx, dy, dz = y[n_joints * 9 : n_joints * 9 + 6].tolist()
    n = max(math.sqrt(dx * dx + dy * dy + dz * dz), EPS)
    length = float(blade_length)
    sword = np.array([[tx, ty, tz], [tx - length * (dx / n), ty - length * (dy / n), tz - length * (dz / n)]])
    return p, axes, sword


def history_indices(n: int, back: tuple[int, ...] = HISTORY) -> np.ndarray:
    """(n, len(back)) frame indices ``t - b`` clamped to the first frame."""
    t = np.arange(n)[:, None]
    return np.maximum(t - np.asarray(back)[None, :], 0)


def clip_features(joint_pos, joint_rot, sword, opponent_sword) -> np.ndarray:
    """(N, F) input features of every frame of a clip, from its own (ground-truth) pose."""
    n = len(joint_pos)
    h = history_indices(n)
    sword = np.asarray(sword, dtype=np.float64)
    opp = np.asarray(opponent_sword, dtype=np.float64)
    return input_features(joint_pos, joint_rot, sword, sword[h], opp, opp[h])


# --- normalisation --------------------------------------------------------------------------
@dataclass(frozen=True)
class Normalisation:
    """Per-column mean and standard deviation, stored with the model (``*_mean``, ``*_std``)."""

    mean: np.ndarray
    std: np.ndarray

    @classmethod
    def fit(cls, x: np.ndarray, min_std: float = 0.01) -> Normalisation:
        x = np.asarray(x, dtype=np.float64)
        # a floor (1 cm, 0.01 of a unit vector or radian) keeps near-constant columns, such as
        # the root's position, from turning small noise into huge normalised values
        std = np.maximum(x.std(axis=0), min_std)
        return cls(x.mean(axis=0).astype(np.float32), std.astype(np.float32))

    def apply(self, x: np.ndarray) -> np.ndarray:
        return (np.asarray(x) - self.mean) / self.std

    def invert(self, z: np.ndarray) -> np.ndarray:
        return np.asarray(z) * self.std + self.mean

    def tensors(self, prefix: str) -> dict[str, np.ndarray]:
        return {f"{prefix}_mean": np.asarray(self.mean, np.float32), f"{prefix}_std": np.asarray(self.std, np.float32)}

    @classmethod
    def from_tensors(cls, tensors: dict[str, np.ndarray], prefix: str) -> Normalisation:
        return cls(np.asarray(tensors[f"{prefix}_mean"], np.float32), np.asarray(tensors[f"{prefix}_std"], np.float32))
