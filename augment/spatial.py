"""Spatial perturbations: height, scale, trajectory and orientation of a gesture stream.

Notation (``touche.geometry``): p positions (N, 3), Q quaternions (N, 4) x y z w; a pose is
p ‖ Q. World +Y up, the player faces -Z. Every function is pure: it returns a new
``GestureStream`` and never touches its input. The frame count, the time axis, the segments,
the labels and the progress are unchanged by these four (only speed re-times a stream).

Each perturbation comes as a pair: ``apply_X(stream, ...)`` applies given values, and
``X(stream, rng, cfg)`` draws the values from the config ranges, applies them and returns
``(new_stream, params)`` where ``params`` (JSON-able) reproduce the copy with ``apply_X``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from augment._common import rounded, section, sinusoids, uniform
from augment._quat import multiply as quat_multiply
from touche.data import GestureStream
from touche.geometry import yaw_of, yaw_rotation

# Scale: the hands' offsets are scaled about the shoulder centre, taken this far below the head.
SHOULDER_BELOW_HEAD_M = 0.25
# Hands closer than the first distance hold one hilt: both move with the scaled midpoint and
# their gap is kept; beyond the second each hand scales alone; in between, a smooth blend.
GRIP_DISTANCE_M = (0.25, 0.45)


def _hands(stream: GestureStream) -> tuple[np.ndarray, np.ndarray]:
    return stream.left.astype(np.float64), stream.right.astype(np.float64)


# --- height ---------------------------------------------------------------------------------
def apply_height(stream: GestureStream, offset_m: float) -> GestureStream:
    """Every device moved up by ``offset_m`` (negative: down): a taller or shorter player.

    ``height_m`` (the subject's body height) follows the head.
    """
    dy = np.array([0.0, float(offset_m), 0.0, 0.0, 0.0, 0.0, 0.0])
    return stream.replace(
        head=stream.head.astype(np.float64) + dy,
        left=stream.left.astype(np.float64) + dy,
        right=stream.right.astype(np.float64) + dy,
        height_m=stream.height_m + float(offset_m),
    )


def height(stream: GestureStream, rng: np.random.Generator, cfg: dict[str, Any] | None = None):
    """Draw ``offset_m`` from ``cfg['offset_m']`` and apply it; returns (stream, params)."""
    c = section("height", cfg)
    params = {"offset_m": rounded(uniform(rng, c["offset_m"]))}
    return apply_height(stream, **params), params


# --- scale ----------------------------------------------------------------------------------
def grip_weight(left_p: np.ndarray, right_p: np.ndarray) -> np.ndarray:
    """(N,) 1 where the hands share the hilt, 0 where they are apart (smoothstep between)."""
    d = np.linalg.norm(right_p - left_p, axis=1)
    lo, hi = GRIP_DISTANCE_M
    x = np.clip((hi - d) / (hi - lo), 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def apply_scale(stream: GestureStream, factor: float) -> GestureStream:
    """Reach and motion size scaled by ``factor`` about the shoulder centre, for both hands.

    Each hand's offset from the shoulder centre (``SHOULDER_BELOW_HEAD_M`` below the head) is
    scaled; while the hands hold the hilt together, they move with their scaled midpoint so the
    grip keeps its exact shape. Orientations and the head are unchanged.
    """
    s = float(factor)
    left, right = _hands(stream)
    anchor = stream.head[:, :3].astype(np.float64) - np.array([0.0, SHOULDER_BELOW_HEAD_M, 0.0])
    mid = 0.5 * (left[:, :3] + right[:, :3])
    w = grip_weight(left[:, :3], right[:, :3])[:, None]
    out = []
    for hand in (left, right):
        p = hand[:, :3]
        # apart: a + s (p - a); together: p + (s - 1)(mid - a); the blend removes the part of
        # the scaling that would change the gap, (s - 1)(p - mid), in proportion to w
        moved = anchor + s * (p - anchor) - w * (s - 1.0) * (p - mid)
        out.append(np.concatenate([moved, hand[:, 3:]], axis=1))
    return stream.replace(left=out[0], right=out[1])


def scale(stream: GestureStream, rng: np.random.Generator, cfg: dict[str, Any] | None = None):
    """Draw ``factor`` from ``cfg['factor']`` and apply it; returns (stream, params)."""
    c = section("scale", cfg)
    params = {"factor": rounded(uniform(rng, c["factor"]))}
    return apply_scale(stream, **params), params


# --- trajectory -----------------------------------------------------------------------------
def trajectory_offsets(stream: GestureStream, amp_m, hz, phase) -> np.ndarray:
    """(N, 3) displacement of the hilt at each frame: Σ_c amp[c] sin(2π hz[c] t + phase[c])."""
    amp = np.asarray(amp_m, dtype=np.float64).reshape(-1, 3)
    u = stream.t - (stream.t[0] if stream.n_frames else 0.0)
    return sinusoids(u, amp, np.asarray(hz, np.float64).reshape(-1), np.asarray(phase, np.float64).reshape(-1, 3))


def apply_trajectory(stream: GestureStream, amp_m, hz, phase) -> GestureStream:
    """Both hands displaced by the same smooth offset (C sinusoids per axis); the head stays.

    ``amp_m`` and ``phase`` are (C, 3) (x y z of each component), ``hz`` is (C,). The hands
    move rigidly together, so the two-handed grip is exactly kept.
    """
    d = trajectory_offsets(stream, amp_m, hz, phase)
    left, right = _hands(stream)
    left[:, :3] += d
    right[:, :3] += d
    return stream.replace(left=left, right=right)


def trajectory(stream: GestureStream, rng: np.random.Generator, cfg: dict[str, Any] | None = None):
    """Draw ``components`` sinusoids from the config ranges and apply them."""
    c = section("trajectory", cfg)
    n = int(c["components"])
    params = {
        "amp_m": rounded(uniform(rng, c["amplitude_m"], (n, 3))),
        "hz": rounded(uniform(rng, c["frequency_hz"], (n,))),
        "phase": rounded(uniform(rng, (0.0, 2.0 * np.pi), (n, 3))),
    }
    return apply_trajectory(stream, **params), params


# --- orientation ----------------------------------------------------------------------------
def mean_heading(stream: GestureStream) -> float:
    """Circular mean of the head's yaw (radians, 0 facing -Z)."""
    yaw = yaw_of(stream.head)
    return float(np.arctan2(np.mean(np.sin(yaw)), np.mean(np.cos(yaw))))


def player_pivot(stream: GestureStream) -> np.ndarray:
    """(3,) the point on the floor plane under the head's mean horizontal position."""
    xz = stream.head[:, [0, 2]].astype(np.float64).mean(axis=0)
    return np.array([xz[0], 0.0, xz[1]])


def apply_orientation(stream: GestureStream, yaw_rad: float, hand_tilt_rad=(0.0, 0.0, 0.0)) -> GestureStream:
    """Turn the whole stream by ``yaw_rad`` about the vertical axis through the player, after
    tilting both hands' orientation by the rotation vector ``hand_tilt_rad`` (x right, y up,
    z backwards of the player's mean heading).

    The tilt is one rotation applied in the world to both hands' orientations (positions stay),
    so the relative orientation of the two controllers, the grip, is unchanged; the yaw is a
    rigid motion, so every distance between devices is unchanged.
    """
    if stream.n_frames == 0:
        return stream
    heading = yaw_rotation(mean_heading(stream))[0]
    tilt = Rotation.from_rotvec(heading.apply(np.asarray(hand_tilt_rad, dtype=np.float64)))
    turn = yaw_rotation(float(yaw_rad))[0]
    pivot = player_pivot(stream)
    q_turn = turn.as_quat()
    q_hand = (turn * tilt).as_quat()
    out = {}
    for key in ("head", "left", "right"):
        pose = getattr(stream, key).astype(np.float64)
        p = pivot + turn.apply(pose[:, :3] - pivot)
        q = quat_multiply(q_turn if key == "head" else q_hand, pose[:, 3:])
        out[key] = np.concatenate([p, q], axis=1)
    return stream.replace(**out)


def orientation(stream: GestureStream, rng: np.random.Generator, cfg: dict[str, Any] | None = None):
    """Draw a yaw and a hand tilt (degrees in the config and in ``params``) and apply them."""
    c = section("orientation", cfg)
    params = {
        "yaw_deg": rounded(uniform(rng, c["yaw_deg"])),
        "hand_tilt_deg": rounded(uniform(rng, c["hand_tilt_deg"], (3,))),
    }
    return apply_orientation_deg(stream, **params), params


def apply_orientation_deg(stream: GestureStream, yaw_deg: float, hand_tilt_deg=(0.0, 0.0, 0.0)) -> GestureStream:
    """:func:`apply_orientation` with the angles in degrees, as ``params`` record them."""
    return apply_orientation(stream, np.radians(float(yaw_deg)), np.radians(np.asarray(hand_tilt_deg, np.float64)))
