"""Shared pieces of the clip generators: the stance, guards, sway and the opponent's blade.

Character space: the character stands at the origin facing +Z; the opponent (the player)
stands about 1.75 m in front of it and faces -Z, so the player's right is +X and a class
direction (right, up) of ``touche.data.schema.CLASS_DIRECTIONS`` is (+X, +Y) here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from collector.synth.kinematics import unit
from touche.data.schema import CLASS_DIRECTIONS
from touche.geometry import DEFAULT_BLADE_M
from touche.skeleton import Skeleton

FPS = 30.0
OPPONENT_BLADE_M = DEFAULT_BLADE_M
# The paper's interaction region: 120 cm wide, 200 cm tall, 70 cm deep in front of the
# character. Centre and size in character space (metres).
REGION_CENTRE = np.array([0.0, 1.0, 0.65])
REGION_SIZE = np.array([1.2, 2.0, 0.7])
# strikes aim at heights the blade can meet: the bottom 30 cm (feet) is left out
STRIKE_Y_RANGE = (0.35, 1.95)


def class_direction(k: int) -> np.ndarray:
    """(3,) unit travel direction of class ``k`` in character space (player's right = +X)."""
    r, u = CLASS_DIRECTIONS[int(k)]
    return np.array([r, u, 0.0])


def slerp_vectors(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Great-circle interpolation of unit vectors a -> b with weights w (T,)."""
    a, b = unit(a), unit(b)
    w = np.asarray(w, dtype=np.float64)[..., None]
    dot = np.clip(np.sum(a * b, axis=-1, keepdims=True), -1.0, 1.0)
    om = np.arccos(dot)
    so = np.sin(om)
    small = so < 1e-6
    safe = np.where(small, 1.0, so)
    out = np.where(small, a * (1 - w) + b * w, (np.sin((1 - w) * om) * a + np.sin(w * om) * b) / safe)
    return unit(out)


def rotate_about(v: np.ndarray, axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues rotation of vectors ``v`` about unit ``axis`` by ``angle`` (broadcasts)."""
    v, k = np.asarray(v, dtype=np.float64), unit(axis)
    a = np.asarray(angle, dtype=np.float64)[..., None]
    return v * np.cos(a) + np.cross(k, v) * np.sin(a) + k * np.sum(k * v, axis=-1, keepdims=True) * (1 - np.cos(a))


def sway(rng: np.random.Generator, n: int, amplitude: float, freq_range=(0.15, 0.5), dims: int = 3) -> np.ndarray:
    """(n, dims) smooth quasi-periodic motion: a sum of three sinusoids per dimension."""
    t = np.arange(n) / FPS
    out = np.zeros((n, dims))
    for _ in range(3):
        f = rng.uniform(*freq_range, size=dims)
        ph = rng.uniform(0, 2 * np.pi, size=dims)
        out += np.sin(2 * np.pi * f * t[:, None] + ph) / 3.0
    return amplitude * out


@dataclass
class Stance:
    ankles: np.ndarray  # (2, 3) left, right
    foot_yaw: np.ndarray  # (2,)


def fighting_stance(skeleton: Skeleton, rng: np.random.Generator, origin_z: float = 0.0) -> Stance:
    """Left foot forward, right foot back, toes turned out; ankles at their rest height."""
    ankle_y = float(skeleton.rest_positions()[skeleton.index("left_foot"), 1])
    w = rng.uniform(0.11, 0.15)
    f = rng.uniform(0.09, 0.14)
    b = rng.uniform(0.10, 0.15)
    ankles = np.array([[w, ankle_y, origin_z + f], [-w, ankle_y, origin_z - b]])
    return Stance(ankles=ankles, foot_yaw=np.array([rng.uniform(0.05, 0.25), -rng.uniform(0.25, 0.5)]))


@dataclass
class Guard:
    hilt: np.ndarray  # (3,) relative to the root
    blade: np.ndarray  # (3,) unit


def character_guard(rng: np.random.Generator) -> Guard:
    """A middle guard: hands in front of the belly, blade up and forward towards the opponent."""
    hilt = np.array([rng.uniform(-0.10, 0.0), rng.uniform(0.98, 1.08), rng.uniform(0.30, 0.36)])
    blade = unit(np.array([rng.uniform(0.0, 0.15), rng.uniform(0.65, 0.85), rng.uniform(0.55, 0.75)]))
    return Guard(hilt=hilt, blade=blade)


def opponent_guard(rng: np.random.Generator, distance_z: float = 0.0) -> Guard:
    """The player's guard: hands about 1.35 m in front of the character, tip towards its chest."""
    hilt = np.array([rng.uniform(0.0, 0.1), rng.uniform(1.05, 1.18), distance_z + rng.uniform(1.30, 1.42)])
    tip = np.array([rng.uniform(-0.05, 0.05), rng.uniform(1.25, 1.4), distance_z + rng.uniform(0.5, 0.6)])
    return Guard(hilt=hilt, blade=unit(tip - hilt))


def opponent_blade(hilt: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """(T, 2, 3) [tip, hilt] of the opponent's blade."""
    return np.stack([hilt + OPPONENT_BLADE_M * unit(direction), hilt], axis=1)


def guard_track(guard: Guard, n: int, rng: np.random.Generator, hilt_amp: float = 0.015, dir_amp: float = 0.04):
    """(hilt (n, 3), blade (n, 3)) of a guard held with a little sway."""
    hilt = guard.hilt[None, :] + sway(rng, n, hilt_amp)
    blade = unit(guard.blade[None, :] + sway(rng, n, dir_amp))
    return hilt, blade
