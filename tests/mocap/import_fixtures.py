"""A synthetic Vicon take with a known answer: the rest skeleton walking, markers on its joints.

The take is written in Vicon's convention (millimetres, Z up) so that the whole pipeline runs:
read -> units and axes -> clean -> map -> resample.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from collector.mocap.c3d import write_c3d
from collector.mocap.markers import Markers
from touche.skeleton import JOINTS, PARENTS, default_skeleton

SK = default_skeleton()
REST = SK.rest_positions()
J = {n: i for i, n in enumerate(JOINTS)}
RATE = 100.0
SPEED = 0.8  # m/s forward


def _subtree(j: int) -> list[int]:
    out = [j]
    for i, p in enumerate(PARENTS):
        if p in out and i not in out:
            out.append(i)
    return out


def walking_joints(n: int = 120) -> np.ndarray:
    """(n, J, 3) world joints, Y up: facing +X of the world, walking, left forearm swinging."""
    t = np.arange(n) / RATE
    frames = np.repeat(REST[None], n, axis=0)
    elbow = REST[J["left_forearm"]]
    sub = _subtree(J["left_forearm"])
    angle = 40.0 * np.sin(2 * np.pi * 0.8 * t)  # degrees about the character's +Z
    for k in range(n):
        r = Rotation.from_euler("z", angle[k], degrees=True)
        frames[k, sub] = elbow + r.apply(REST[sub] - elbow)
    frames[:, :, 2] += SPEED * t[:, None]  # forward in character space
    world = Rotation.from_euler("y", 90, degrees=True)  # character +Z -> world +X
    return world.apply(frames.reshape(-1, 3)).reshape(frames.shape) + np.array([0.5, 0.0, 1.0])


def yup_to_vicon(p: np.ndarray) -> np.ndarray:
    """Y-up metres -> Vicon Z-up millimetres (the inverse of (x, y, z) -> (x, z, -y))."""
    return np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1) * 1000.0


def walking_markers(n: int = 120, gaps: bool = True) -> Markers:
    joints = walking_joints(n)
    world = Rotation.from_euler("y", 90, degrees=True)
    hipf = joints[:, J["hips"]] + world.apply([0.0, 0.0, 0.1])
    hand = joints[:, J["right_hand"]]
    tip = hand + world.apply([0.0, 0.3, 0.9])
    opp_hilt = joints[:, J["head"]] + world.apply([0.0, 0.2, 1.2])
    opp_tip = opp_hilt + world.apply([0.5, 0.0, -0.8])
    pos = np.concatenate([joints[:, 1:], hipf[:, None], tip[:, None], hand[:, None], opp_tip[:, None], opp_hilt[:, None]], axis=1)
    labels = [f"Actor:J_{n}" for n in JOINTS[1:]] + ["Actor:HIPF", "Actor:SW_TIP", "Actor:SW_HILT", "Sword:OPP_TIP", "Sword:OPP_HILT"]
    # the spine marker sways on the skin (zero at the first frame), so no markers carry it
    # rigidly: its short gap is the spline's
    t = np.arange(n) / RATE
    pos[:, labels.index("Actor:J_spine")] += world.apply([0.02, 0.0, 0.0]) * np.sin(2 * np.pi * 1.3 * t)[:, None]
    pos = yup_to_vicon(pos)
    if gaps:
        pos[40:46, labels.index("Actor:J_spine")] = np.nan  # a short gap: spline-filled
    return Markers(pos, tuple(labels), rate=RATE, units="mm")


def mapping_doc() -> dict:
    joints = {n: {"markers": [f"J_{n}"]} for n in JOINTS[1:] if n != "head_end"}
    joints["hips"]["axes"] = {"x": [["J_right_upleg"], ["J_left_upleg"]], "z": [["J_hips"], ["HIPF"]]}
    joints["head_end"] = {"derive": "rest"}
    return {
        "format": "touche-mapping", "version": 1, "name": "test joints", "source": "markers", "up_axis": "Z",
        "joints": joints,
        "sword": {"tip": ["SW_TIP"], "hilt": ["SW_HILT"]},
        "opponent_sword": {"tip": ["OPP_TIP"], "hilt": ["OPP_HILT"]},
    }


def write_take(folder: Path, name: str = "walk.c3d", n: int = 120, gaps: bool = True) -> tuple[Path, Path]:
    folder.mkdir(parents=True, exist_ok=True)
    c3d = folder / name
    write_c3d(walking_markers(n, gaps), c3d)
    mapping = folder / "mapping.json"
    mapping.write_text(json.dumps(mapping_doc()))
    return c3d, mapping
