"""``MocapClip``: one clip of the defence character in character space, array-first.

Glossary: ``joint_pos`` (N, J, 3) global joint positions in metres; ``joint_rot`` (N, J, 4)
global joint rotations as quaternions (x, y, z, w); ``sword`` and ``opponent_sword`` (N, 2, 3)
as [tip, hilt] of the character's and of the player's blade.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from touche.data.gestures import quat_problem, rate_problem, time_problem
from touche.data.names import name_problem
from touche.data.schema import CLIP_KINDS, MOCAP_FPS, N_CLASSES


@dataclass(frozen=True, eq=False)
class MocapClip:
    name: str
    t: np.ndarray
    joint_pos: np.ndarray
    joint_rot: np.ndarray
    sword: np.ndarray
    opponent_sword: np.ndarray
    fps: float = MOCAP_FPS
    kind: str = "defence"
    direction: int = 0
    source: str = ""
    cleaning: dict[str, Any] = field(default_factory=dict)
    attrs: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "name", str(self.name))
        set_(self, "t", np.array(self.t, dtype=np.float64).reshape(-1))
        n = self.t.shape[0]
        pos = np.array(self.joint_pos, dtype=np.float32)
        if pos.ndim != 3 or pos.shape[0] != n or pos.shape[2] != 3:
            raise ValueError(f"clip {self.name!r}: joint_pos has shape {pos.shape}, expected ({n}, J, 3)")
        rot = np.array(self.joint_rot, dtype=np.float32)
        if rot.shape != (n, pos.shape[1], 4):
            raise ValueError(f"clip {self.name!r}: joint_rot has shape {rot.shape}, expected ({n}, {pos.shape[1]}, 4)")
        set_(self, "joint_pos", pos)
        set_(self, "joint_rot", rot)
        for key in ("sword", "opponent_sword"):
            arr = np.array(getattr(self, key), dtype=np.float32)
            if arr.shape != (n, 2, 3):
                raise ValueError(f"clip {self.name!r}: {key} has shape {arr.shape}, expected ({n}, 2, 3)")
            set_(self, key, arr)
        if self.kind not in CLIP_KINDS:
            raise ValueError(f"clip {self.name!r}: kind {self.kind!r} is not one of {', '.join(CLIP_KINDS)}")
        if not 0 <= int(self.direction) < N_CLASSES:
            raise ValueError(f"clip {self.name!r}: direction {self.direction} is not a class index")
        set_(self, "direction", int(self.direction))
        set_(self, "fps", float(self.fps))
        set_(self, "cleaning", dict(self.cleaning))
        set_(self, "attrs", dict(self.attrs))

    def replace(self, **changes: Any) -> MocapClip:
        return dataclasses.replace(self, **changes)

    @property
    def n_frames(self) -> int:
        return int(self.t.shape[0])

    @property
    def n_joints(self) -> int:
        return int(self.joint_pos.shape[1])

    @property
    def duration(self) -> float:
        return float(self.n_frames / self.fps) if self.n_frames else 0.0

    def problems(self) -> list[str]:
        out = [f"name {p}" for p in [name_problem(self.name)] if p]
        out += [p for p in (time_problem(self.t), rate_problem(self.fps)) if p]
        for key in ("joint_pos", "sword", "opponent_sword"):
            if not np.all(np.isfinite(getattr(self, key))):
                out.append(f"{key} holds NaN or infinite values")
        q = quat_problem(self.joint_rot, "joint_rot")
        if q:
            out.append(q)
        return out
