"""Small gesture and mocap fixtures with known answers, made in code."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from touche.data import GestureStream, MocapClip
from touche.skeleton import default_skeleton


def make_stream(name: str = "s0", n: int = 900, segments=((100, 190, 3), (400, 470, 5, 5, 0)), seed: int = 0, **kw) -> GestureStream:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 90.0
    head = np.zeros((n, 7))
    head[:, :3] = [0.0, 1.7, 0.0]
    head[:, 3:] = Rotation.from_euler("y", 0.1 * np.sin(t)[:, None]).as_quat()
    left = head.copy()
    left[:, :3] += [-0.1, -0.5, -0.3]
    right = head.copy()
    right[:, :3] += [0.1, -0.4, -0.3] + 0.05 * rng.standard_normal(3)
    right[:, 3:] = Rotation.from_euler("x", 0.5 * np.sin(2 * t)[:, None]).as_quat()
    return GestureStream.from_segments(name, t, head, left, right, list(segments), subject="s01", source="test", **kw)


def make_clip(name: str = "c0", n: int = 60, kind: str = "defence", direction: int = 0) -> MocapClip:
    sk = default_skeleton()
    pos = np.repeat(sk.rest_positions()[None], n, axis=0)
    pos[:, :, 0] += np.linspace(0, 0.1, n)[:, None]
    rot = np.tile([0.0, 0.0, 0.0, 1.0], (n, sk.n_joints, 1))
    sword = np.tile([[0.3, 1.8, 0.4], [0.0, 1.1, 0.2]], (n, 1, 1))
    opp = np.tile([[0.0, 1.5, 0.6], [0.2, 1.2, 1.5]], (n, 1, 1))
    return MocapClip(name, np.arange(n) / 30.0, pos, rot, sword, opp, kind=kind, direction=direction, source="test")
