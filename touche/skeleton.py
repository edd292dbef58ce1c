"""The 24-joint skeleton of the defence character, defined once.

Character space (ARCHITECTURE.md): root on the floor between the feet, +Y up, the character
facing +Z (towards the player), so the character's left side is +X.

Glossary: ``p`` positions (..., 3) in metres, ``Q`` quaternions (..., 4) as (x, y, z, w),
scalar last, as ``scipy.spatial.transform.Rotation`` uses them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# name, parent, rest offset from the parent for a 1.75 m tall character (metres)
_JOINTS_24: tuple[tuple[str, str | None, tuple[float, float, float]], ...] = (
    ("root", None, (0.0, 0.0, 0.0)),
    ("hips", "root", (0.0, 0.98, 0.0)),
    ("spine", "hips", (0.0, 0.10, 0.0)),
    ("spine1", "spine", (0.0, 0.12, 0.0)),
    ("spine2", "spine1", (0.0, 0.12, 0.0)),
    ("neck", "spine2", (0.0, 0.16, 0.0)),
    ("head", "neck", (0.0, 0.09, 0.02)),
    ("head_end", "head", (0.0, 0.18, 0.0)),
    ("left_shoulder", "spine2", (0.03, 0.12, 0.0)),
    ("left_arm", "left_shoulder", (0.16, 0.0, 0.0)),
    ("left_forearm", "left_arm", (0.28, 0.0, 0.0)),
    ("left_hand", "left_forearm", (0.26, 0.0, 0.0)),
    ("right_shoulder", "spine2", (-0.03, 0.12, 0.0)),
    ("right_arm", "right_shoulder", (-0.16, 0.0, 0.0)),
    ("right_forearm", "right_arm", (-0.28, 0.0, 0.0)),
    ("right_hand", "right_forearm", (-0.26, 0.0, 0.0)),
    ("left_upleg", "hips", (0.09, -0.05, 0.0)),
    ("left_leg", "left_upleg", (0.0, -0.44, 0.0)),
    ("left_foot", "left_leg", (0.0, -0.42, 0.0)),
    ("left_toe", "left_foot", (0.0, -0.06, 0.13)),
    ("right_upleg", "hips", (-0.09, -0.05, 0.0)),
    ("right_leg", "right_upleg", (0.0, -0.44, 0.0)),
    ("right_foot", "right_leg", (0.0, -0.42, 0.0)),
    ("right_toe", "right_foot", (0.0, -0.06, 0.13)),
)

JOINTS: tuple[str, ...] = tuple(j[0] for j in _JOINTS_24)
PARENTS: tuple[int, ...] = tuple(-1 if p is None else JOINTS.index(p) for _, p, _ in _JOINTS_24)
N_JOINTS = len(JOINTS)
REFERENCE_HEIGHT_M = 1.75


@dataclass(frozen=True)
class Skeleton:
    """Joint names, parent indices (-1 for the root) and rest offsets (J, 3) in metres."""

    joints: tuple[str, ...]
    parents: tuple[int, ...]
    offsets: np.ndarray = field(repr=False)

    def __post_init__(self) -> None:
        offsets = np.array(self.offsets, dtype=np.float32).reshape(-1, 3)
        object.__setattr__(self, "joints", tuple(str(j) for j in self.joints))
        object.__setattr__(self, "parents", tuple(int(p) for p in self.parents))
        object.__setattr__(self, "offsets", offsets)
        n = len(self.joints)
        if len(self.parents) != n or offsets.shape[0] != n:
            raise ValueError(
                f"skeleton has {n} joints, {len(self.parents)} parents and {offsets.shape[0]} offsets"
            )
        for i, p in enumerate(self.parents):
            if p >= i or (p < 0 and i != 0):
                raise ValueError(
                    f"joint {i} ({self.joints[i]!r}) has parent {p}: parents must precede children "
                    "and only joint 0 is the root"
                )

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    def index(self, name: str) -> int:
        try:
            return self.joints.index(name)
        except ValueError:
            raise KeyError(f"no joint {name!r} in skeleton") from None

    def bones(self) -> list[tuple[int, int]]:
        """(parent, child) index pairs of every bone."""
        return [(p, i) for i, p in enumerate(self.parents) if p >= 0]

    def rest_positions(self) -> np.ndarray:
        """(J, 3) global rest positions: offsets accumulated down the tree."""
        pos = np.zeros((self.n_joints, 3), dtype=np.float64)
        for i, p in enumerate(self.parents):
            pos[i] = self.offsets[i] + (pos[p] if p >= 0 else 0.0)
        return pos

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Skeleton):
            return NotImplemented
        return (
            self.joints == other.joints
            and self.parents == other.parents
            and np.allclose(self.offsets, other.offsets)
        )

    __hash__ = None  # type: ignore[assignment]


def default_skeleton(height_m: float = REFERENCE_HEIGHT_M) -> Skeleton:
    """The 24-joint skeleton scaled to a character ``height_m`` tall (top of head)."""
    offsets = np.array([o for _, _, o in _JOINTS_24], dtype=np.float64)
    return Skeleton(JOINTS, PARENTS, offsets * (height_m / REFERENCE_HEIGHT_M))
