"""The one world <-> character transform of the fight, and the player's devices in it.

World (ARCHITECTURE.md): right-handed, +Y up, the floor at y = 0, the player facing -Z.
Character space: the root on the floor between the feet, +Y up, the character facing +Z.
The character stands in the world on the floor, turned about +Y by ``yaw``::

    world = R_y(yaw) · c + origin          c = R_y(yaw)ᵀ · (world - origin)

with ``origin`` on the floor (y = 0) and ``R_y(yaw) · (0, 0, 1) = (sin yaw, 0, cos yaw)`` the
character's facing direction in the world. A player at the world origin facing -Z (yaw 0 in
``touche.geometry.yaw_of``) with the character ``d`` metres in front of them gives
``origin = (0, 0, -d)``, ``yaw = 0``: character space is then the world shifted by ``d`` along
-Z, and the character's left (+X) is the player's right, as in the mocap (``opponent_sword``
about 1.4 m in front of the character).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


class CharacterFrame:
    """Where the character stands: ``origin`` (3,) on the floor and its heading ``yaw`` (rad)."""

    __slots__ = ("_r", "origin", "yaw")

    def __init__(self, origin=(0.0, 0.0, 0.0), yaw: float = 0.0) -> None:
        o = np.asarray(origin, np.float64).reshape(3)
        self.origin = np.array([o[0], 0.0, o[2]])
        self.yaw = float(yaw)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        self._r = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # columns: character X, Y, Z in the world

    @classmethod
    def facing(cls, target, distance: float, from_direction) -> CharacterFrame:
        """The character ``distance`` m from ``target`` (a point, usually the player's head)
        along the floor direction ``from_direction`` (3,), facing the target."""
        d = np.asarray(from_direction, np.float64).copy()
        d[1] = 0.0
        n = float(np.linalg.norm(d))
        d = d / n if n > 1e-9 else np.array([0.0, 0.0, -1.0])
        target = np.asarray(target, np.float64)
        origin = target + distance * d
        return cls(origin, math.atan2(-d[0], -d[2]))  # facing -d, towards the target

    # --- points and poses ----------------------------------------------------------------
    def to_world(self, p: np.ndarray) -> np.ndarray:
        """(..., 3) character-space points in the world."""
        return np.asarray(p, np.float64) @ self._r.T + self.origin

    def to_character(self, p: np.ndarray) -> np.ndarray:
        """(..., 3) world points in character space."""
        return (np.asarray(p, np.float64) - self.origin) @ self._r

    def distance_to(self, world_point, root_c=(0.0, 0.0, 0.0)) -> float:
        """Floor distance from the character's root (at ``root_c`` in character space) to a world point."""
        (r00, _, r02), _, (r20, _, r22) = self._r.tolist()
        x = self.origin[0] + r00 * float(root_c[0]) + r02 * float(root_c[2])
        z = self.origin[2] + r20 * float(root_c[0]) + r22 * float(root_c[2])
        return math.hypot(float(world_point[0]) - x, float(world_point[2]) - z)

    def yaw_quaternion(self) -> np.ndarray:
        """(4,) the frame's rotation, x y z w."""
        return np.array([0.0, math.sin(0.5 * self.yaw), 0.0, math.cos(0.5 * self.yaw)])

    def as_pose(self) -> np.ndarray:
        """(7,) the frame as a pose x y z qx qy qz qw (what a fight recording stores per frame)."""
        return np.concatenate([self.origin, self.yaw_quaternion()])

    def to_dict(self) -> dict[str, Any]:
        return {"origin": self.origin.tolist(), "yaw": self.yaw}

    @classmethod
    def from_pose(cls, pose: np.ndarray) -> CharacterFrame:
        """Inverse of :meth:`as_pose` (the rotation must be about +Y)."""
        pose = np.asarray(pose, np.float64)
        return cls(pose[:3], 2.0 * math.atan2(pose[4], pose[6]))


def rotate_vector(q, v) -> list[float]:
    """``v`` (3 floats) rotated by the unit quaternion ``q`` (x, y, z, w), on plain floats.

    ``v' = v + 2w (u × v) + 2 u × (u × v)`` with ``u = (x, y, z)``: a few hundred ns where
    scipy's ``Rotation`` costs tens of µs per call (the fight does this every frame).
    """
    x, y, z, w = float(q[0]), float(q[1]), float(q[2]), float(q[3])
    vx, vy, vz = float(v[0]), float(v[1]), float(v[2])
    tx, ty, tz = 2.0 * (y * vz - z * vy), 2.0 * (z * vx - x * vz), 2.0 * (x * vy - y * vx)
    return [vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz), vz + w * tz + (x * ty - y * tx)]


def device_points(pose, offsets) -> np.ndarray:
    """(K, 3) world points of a tracked device's local offsets (K, 3), pose x y z qx qy qz qw."""
    p, q = pose[:3], pose[3:7]
    return np.array([[p[0] + r[0], p[1] + r[1], p[2] + r[2]] for r in (rotate_vector(q, o) for o in offsets)])
