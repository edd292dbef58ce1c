"""Synthetic gesture streams for tests and benchmarks: smooth random motion with segments.

Not a model of real play (``collector`` makes plausible strikes); it exercises every case the
perturbations must handle: hands together and apart, adjacent and one-frame segments, tracking
gaps, flagged segments, irregular time stamps.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from touche.data import GestureStream
from touche.data.schema import N_CLASSES, SEGMENT_DTYPE


def _smooth(rng: np.random.Generator, u: np.ndarray, dims: int, amp: float, max_hz: float, comps: int = 3) -> np.ndarray:
    """(N, dims) sum of ``comps`` random sinusoids per dimension."""
    a = rng.uniform(0, amp / comps, (comps, dims))
    f = rng.uniform(0.05, max_hz, (comps, dims))
    ph = rng.uniform(0, 2 * np.pi, (comps, dims))
    return np.sum(a[None] * np.sin(2 * np.pi * f[None] * u[:, None, None] + ph[None]), axis=1)


def random_segments(rng: np.random.Generator, n_frames: int, n_segments: int) -> np.ndarray:
    """``n_segments`` sorted, disjoint segments of at least one frame (some may touch)."""
    m = max(0, min(int(n_segments), n_frames))
    seg = np.zeros(m, dtype=SEGMENT_DTYPE)
    if m == 0:
        return seg
    w = rng.dirichlet(np.ones(2 * m + 1))
    spans = np.floor(w * (n_frames - m)).astype(np.int64)
    spans[1::2] += 1  # lengths (odd positions) at least one frame
    edges = np.cumsum(spans)
    seg["start"] = edges[0::2][:m]
    seg["stop"] = edges[1::2]
    seg["label"] = rng.integers(1, N_CLASSES, m)
    seg["prompted"] = np.where(rng.random(m) < 0.9, seg["label"], rng.integers(0, N_CLASSES, m))
    seg["flags"] = np.where(rng.random(m) < 0.1, rng.choice([1, 8, 16, 128], m), 0)
    return seg


def random_stream(
    rng: np.random.Generator,
    n_frames: int = 900,
    n_segments: int | None = None,
    *,
    name: str = "synthetic",
    fps: float = 90.0,
    jitter: bool = False,
) -> GestureStream:
    """A stream of smooth random head and hand motion with random labelled segments."""
    n = int(n_frames)
    u = np.arange(n, dtype=np.float64) / fps
    t = u + (rng.uniform(-0.3, 0.3, n) / fps if jitter else 0.0)
    t = t - t[0] if n else t
    head_p = np.array([0.0, 1.65, 0.0]) + _smooth(rng, u, 3, 0.08, 0.5)
    head_r = Rotation.from_rotvec(_smooth(rng, u, 3, 0.5, 0.4) * np.array([0.4, 1.0, 0.2]))
    right_p = np.array([0.15, 1.25, -0.35]) + _smooth(rng, u, 3, 0.6, 1.5)
    right_r = Rotation.from_rotvec(_smooth(rng, u, 3, 2.0, 1.0))
    # the left hand holds the hilt below the right one, or lets go for a while
    grip = right_p + right_r.apply([0.0, 0.0, 0.12])
    apart = np.array([-0.25, 1.0, -0.15]) + _smooth(rng, u, 3, 0.1, 0.5)
    hold = 0.5 + 0.5 * np.tanh(3.0 * _smooth(rng, u, 1, 1.0, 0.2)[:, :1] + 1.0)
    left_p = hold * grip + (1 - hold) * apart
    left_r = right_r * Rotation.from_rotvec(_smooth(rng, u, 3, 0.2, 0.5))
    seg = random_segments(rng, n, n_segments if n_segments is not None else max(1, n // 120))
    tracked = np.ones((n, 3), dtype=bool)
    if n > 20 and rng.random() < 0.5:
        a = int(rng.integers(0, n - 10))
        tracked[a : a + int(rng.integers(1, 10)), int(rng.integers(0, 3))] = False
    poses = [np.concatenate([p, r.as_quat()], axis=1) for p, r in ((head_p, head_r), (left_p, left_r), (right_p, right_r))]
    return GestureStream.from_segments(
        name, t, *poses, seg, tracked=tracked, fps=fps, subject="s00", source="simulated",
        started="2026-12-13T09:00:00+00:00", height_m=1.78,
        frame_flags=np.where(rng.random(n) < 0.01, 1, 0).astype(np.uint8),
    )
