"""Gesture streams with known answers for the labeler's tests, made in code.

The player stands at the origin facing -Z (right is +X, up is +Y); the blade runs along the
right controller's -Z axis. Each gesture moves the right hand 0.5 m along its class direction
(or along ``motion`` when a test plants a mislabelled direction).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from touche.data import Dataset, GestureStream, MocapClip, SegmentFlag, make_segments
from touche.data.schema import CLASS_DIRECTIONS
from touche.skeleton import default_skeleton

FPS = 90.0
REST = np.array([0.25, 1.1, -0.35])


def gesture_stream(name: str = "s0", plan=None, *, gap: int = 60, lead: int = 45, seed: int = 0,
                   subject: str = "s01", dropouts=(), **kw) -> GestureStream:
    """``plan``: rows (label, frames[, motion_label]); ``dropouts``: (start, stop) of the right hand."""
    if plan is None:
        plan = [(c, 60 + 6 * c) for c in range(1, 9)]
    rng = np.random.default_rng(seed)
    rows, f = [], lead
    for row in plan:
        rows.append((f, f + int(row[1]), int(row[0])))
        f += int(row[1]) + gap
    n = f + lead
    t = np.arange(n) / FPS
    head = np.zeros((n, 7))
    head[:, :3] = [0.0, 1.7, 0.0]
    head[:, 3:] = [0, 0, 0, 1]
    left = np.zeros((n, 7))
    left[:, :3] = REST + [-0.08, -0.12, 0.05]
    left[:, 3:] = Rotation.from_euler("x", 0.6).as_quat()
    right = np.zeros((n, 7))
    right[:, :3] = REST
    right[:, 3:] = Rotation.from_euler("x", 0.6).as_quat()
    for (a, z, label), row in zip(rows, plan):
        motion = int(row[2]) if len(row) > 2 else label
        dx, dy = CLASS_DIRECTIONS[motion]
        s = np.linspace(0, 1, z - a)
        s = s * s * (3 - 2 * s)  # smoothstep
        offs = (s - 0.5)[:, None] * 0.5 * np.array([dx, dy, 0.0])
        right[a:z, :3] = REST + offs
        left[a:z, :3] = REST + [-0.08, -0.12, 0.05] + offs * 0.8
        # return to rest in the gap
        back = min(gap, n - z)
        r = np.linspace(1, 0, back)[:, None]
        right[z:z + back, :3] = REST + r * offs[-1]
        left[z:z + back, :3] = REST + [-0.08, -0.12, 0.05] + r * offs[-1] * 0.8
        # and wind up before the press
        pre = min(gap // 2, a)
        w = np.linspace(0, 1, pre)[:, None]
        right[a - pre:a, :3] = REST + w * offs[0]
        left[a - pre:a, :3] = REST + [-0.08, -0.12, 0.05] + w * offs[0] * 0.8
    for dev in (head, left, right):
        dev[:, :3] += rng.normal(0, 0.0005, (n, 3))
    tracked = np.ones((n, 3), bool)
    for a, z in dropouts:
        tracked[a:z, 2] = False
        right[a:z] = right[a - 1]
    return GestureStream.from_segments(name, t, head, left, right, make_segments(rows), tracked=tracked,
                                       subject=subject, source="simulated", started="2026-12-13T08:00:00+00:00", **kw)


def planted_stream(name: str = "planted") -> tuple[GestureStream, dict[str, int]]:
    """A stream with one mislabelled direction, one too-short press and one tracking dropout.

    Returns the stream and the segment index of each planted problem.
    """
    plan = [(1, 70), (3, 70, 7), (5, 70), (2, 4), (7, 70), (4, 70), (6, 70), (8, 70), (3, 70)]
    s = gesture_stream(name, plan)
    a = int(s.segments["start"][4])
    s = gesture_stream(name, plan, dropouts=[(a + 20, a + 45)])
    return s, {"direction_mismatch": 1, "too_short": 3, "tracking_lost": 4}


def write_gestures(path, streams) -> None:
    with Dataset.create(path, "gestures", overwrite=True) as ds:
        for s in streams:
            ds.write_stream(s)


def mocap_file(path, n: int = 60) -> None:
    sk = default_skeleton()
    rest = sk.rest_positions()
    with Dataset.create(path, "mocap", overwrite=True) as ds:
        ds.write_skeleton(sk)
        for i, (kind, cleaning) in enumerate([
            # the collector's cleaning report (collector/mocap/clean.py), cut down
            ("defence", {"summary": {"gaps": 3, "missing_before": 40, "filled_spline": 40, "missing_after": 0,
                                     "gaps_left": 0}, "markers": {"LWRA": {"missing_after": 0}}}),
            ("attack", {"summary": {"gaps": 2, "missing_before": 17, "filled_spline": 5, "missing_after": 12,
                                    "gaps_left": 1}, "markers": {"LWRA": {"missing_after": 12},
                                                                 "RFIN": {"missing_after": 0}}}),
        ]):
            pos = np.repeat(rest[None], n, 0) + np.linspace(0, 0.2, n)[:, None, None]
            rot = np.zeros((n, sk.n_joints, 4))
            rot[..., 3] = 1
            sword = np.zeros((n, 2, 3))
            sword[:, 0] = [0.3, 1.6, 0.6]
            sword[:, 1] = [0.3, 1.0, 0.2]
            ds.write_clip(MocapClip(f"clip{i}", np.arange(n) / 30.0, pos, rot, sword, sword * [1, 1, -1],
                                    kind=kind, direction=3 if kind == "attack" else 0, source="synthetic",
                                    cleaning=cleaning))


__all__ = ["SegmentFlag", "gesture_stream", "mocap_file", "planted_stream", "write_gestures"]
