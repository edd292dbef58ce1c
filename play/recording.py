"""Recording a fight frame by frame into a :class:`touche.data.fight.FightRecording`.

Arrays grow in blocks (no per-frame Python objects are kept). The character's rotations are
kept as the per-frame X/Y axes the animation produces and turned into quaternions once, for
the whole fight, when the recording is taken (``axes_to_quaternions`` is vectorised).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from touche.data.fight import LAYOUT, STATES, FightRecording
from touche.features.defence import axes_to_quaternions
from touche.runtime.fight import FrameResult
from touche.skeleton import Skeleton

BLOCK = 4096


class FightRecorder:
    def __init__(self, skeleton: Skeleton) -> None:
        self.skeleton = skeleton
        self.n = 0
        j = skeleton.n_joints
        shapes = {name: tuple(j if d == "J" else d for d in tail) for name, (_, tail) in LAYOUT.items()}
        shapes["character/axes"] = (j, 6)
        del shapes["character/joint_rot"]
        self._dtypes = {name: np.dtype(LAYOUT[name][0]) if name in LAYOUT else np.dtype("<f4") for name in shapes}
        self._shapes = shapes
        self._a = {name: np.zeros((BLOCK,) + s, self._dtypes[name]) for name, s in shapes.items()}
        self._state = {s: i for i, s in enumerate(STATES)}

    def add(self, r: FrameResult, poses: np.ndarray, tracked: np.ndarray, button: bool) -> None:
        """One frame: the fight's result and the player's input (3, 7) that produced it."""
        if self.n == len(self._a["player/t"]):
            for name, arr in self._a.items():
                self._a[name] = np.concatenate([arr, np.zeros_like(arr[:BLOCK])])
        i, a = self.n, self._a
        a["player/t"][i] = r.t
        a["player/head"][i], a["player/left"][i], a["player/right"][i] = poses
        a["player/tracked"][i], a["player/button"][i] = tracked, button
        a["character/joint_pos"][i] = r.pose.joint_pos
        a["character/axes"][i] = r.pose.axes
        a["character/sword"][i] = r.pose.sword
        a["character/placement"][i] = r.placement.as_pose()
        a["character/state"][i] = self._state[r.state]
        a["recognition/label"][i] = r.recognition.label
        a["recognition/progress"][i] = r.recognition.progress
        self.n += 1

    def recording(self, events: list[dict[str, Any]], **header: Any) -> FightRecording:
        """The frames so far with ``events`` and the header fields of :class:`FightRecording`."""
        arrays = {name: arr[: self.n].copy() for name, arr in self._a.items()}
        axes = arrays.pop("character/axes").astype(np.float64)
        arrays["character/joint_rot"] = axes_to_quaternions(axes).astype(np.float32) if self.n else np.zeros(
            (0, self.skeleton.n_joints, 4), np.float32)
        return FightRecording(self.skeleton, arrays, list(events), **header)
