"""A small synthetic gestures stream with known labels, for tests, benches and smoke runs."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from touche.data import N_CLASSES, GestureStream
from touche.data.schema import CLASS_DIRECTIONS


def toy_stream(
    name: str = "toy",
    *,
    seed: int = 0,
    n_gestures: int = 8,
    height_m: float = 1.75,
    fps: float = 90.0,
    labels: list[int] | None = None,
    flags: dict[int, int] | None = None,
) -> GestureStream:
    """A small synthetic stream: both hands sweep the sword along each class's direction.

    Idle frames (with a return movement) between strikes; strike ``i`` carries ``flags[i]``.
    Deliberately simple: for tests and smoke runs, not a substitute for the collector's
    virtual players.
    """
    rng = np.random.default_rng(seed)
    labels = labels if labels is not None else [int(v) for v in rng.integers(1, N_CLASSES, size=n_gestures)]
    eye = height_m * 0.93
    rest = np.array([0.12, eye - 0.45, -0.35])
    pos, segs = [], []
    cur = rest.copy()
    frame = 0
    for i, lab in enumerate(labels):
        idle = int(rng.integers(int(0.4 * fps), int(1.0 * fps)))
        dr, du = CLASS_DIRECTIONS[lab]
        d = np.array([dr, du, 0.0])
        start = rest - 0.25 * d
        # idle: drift back to the start of the next strike
        s = np.linspace(0, 1, idle)[:, None]
        pos.append(cur + (start - cur) * (3 * s**2 - 2 * s**3) + rng.normal(0, 0.004, (idle, 3)))
        frame += idle
        n = int(rng.integers(int(0.35 * fps), int(0.6 * fps)))
        s = np.linspace(0, 1, n)[:, None]
        pos.append(start + 0.5 * d * (3 * s**2 - 2 * s**3) + rng.normal(0, 0.004, (n, 3)))
        segs.append((frame, frame + n, lab, lab, (flags or {}).get(i, 0)))
        frame += n
        cur = start + 0.5 * d
    tail = int(0.5 * fps)
    pos.append(cur + rng.normal(0, 0.004, (tail, 3)))
    frame += tail
    right_p = np.concatenate(pos)
    # the blade points up and forward, tilting with the sweep
    vel = np.gradient(right_p, axis=0) * fps
    tilt = np.column_stack([-0.6 + 0.3 * vel[:, 1], -0.3 * vel[:, 0], np.zeros(frame)])
    right_q = Rotation.from_rotvec(tilt).as_quat()
    left_p = right_p + np.array([0.0, -0.12, 0.03])
    head_p = np.column_stack([np.zeros(frame), np.full(frame, eye), np.zeros(frame)]) + rng.normal(0, 0.003, (frame, 3))
    head_q = Rotation.from_euler("y", (rng.normal(0, 0.05) + 0.02 * np.sin(np.arange(frame) / fps))[:, None]).as_quat()
    t = np.arange(frame) / fps
    return GestureStream.from_segments(
        name, t, np.column_stack([head_p, head_q]), np.column_stack([left_p, right_q]),
        np.column_stack([right_p, right_q]), segs, fps=fps, subject=f"toy{seed}", source="toy", height_m=height_m,
    )
