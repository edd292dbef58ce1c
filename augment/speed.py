"""Speed: time-warp a gesture stream by a smooth random warp, resampled at its own rate.

The playback rate at input time u is ``r(u) = factor · exp(Σ_c a_c sin(2π f_c u + φ_c))``
(1 = as recorded, above 1 = faster). Output time is ``τ(u) = ∫ du / r``; output frame j at
``τ = j / fps`` shows the input at ``u(τ)``, i.e. at the continuous input frame ``c_j``:

- positions interpolate linearly between the frames either side of ``c_j``; rotations are
  slerped (the maths of ``scipy.spatial.transform.Slerp``, in numpy: ``augment._quat``);
- per-frame states (tracked, button, frame_flags) are held from frame ``floor(c_j)``;
- a segment ``[start, stop)`` becomes the output frames whose ``floor(c_j)`` lies in it, so
  the labels follow the warp exactly; label and progress are then re-derived from the new
  segment table (progress 0 → 1 over each segment). A segment the warp would skip keeps one
  frame, so no gesture is lost.

With no wobble, segment durations are divided by ``factor`` (±1 frame).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from augment._common import rounded, section, sinusoids, uniform
from augment._quat import slerp_frames
from touche import ToucheError
from touche.data import GestureStream


def warp_indices(stream: GestureStream, factor: float, wobble=()) -> np.ndarray:
    """(M,) continuous input frame index shown at each output frame (non-decreasing).

    ``wobble`` is a list of ``(amplitude, hz, phase)`` of the log-rate sinusoids.
    """
    n = stream.n_frames
    u = stream.t - stream.t[0]
    w = np.asarray(wobble, dtype=np.float64).reshape(-1, 3)
    log_rate = np.log(float(factor)) + sinusoids(u, w[:, 0], w[:, 1], w[:, 2])
    inv_rate = np.exp(-log_rate)  # dτ/du at each input frame
    tau = np.concatenate([[0.0], np.cumsum(0.5 * (inv_rate[1:] + inv_rate[:-1]) * np.diff(u))])
    n_out = int(np.floor(tau[-1] * stream.fps + 1e-6)) + 1
    tau_out = np.arange(n_out, dtype=np.float64) / stream.fps
    return np.interp(tau_out, tau, np.arange(n, dtype=np.float64))


def warp_segments(segments: np.ndarray, held: np.ndarray) -> np.ndarray:
    """Segments carried through the warp: output frames whose held input frame lies inside.

    ``held`` (M,) is the non-decreasing integer input frame of each output frame. A segment
    with no output frame keeps one (taken from its neighbours' slack), so every gesture and
    its class survive; segments stay sorted and disjoint.
    """
    out = segments.copy()
    m, n_out = len(segments), held.shape[0]
    if m == 0:
        return out
    if m > n_out:
        raise ToucheError(f"speed warp leaves {n_out} frames for {m} gestures")
    start = np.searchsorted(held, segments["start"], side="left").astype(np.int64)
    stop = np.searchsorted(held, segments["stop"], side="left").astype(np.int64)
    # forward: each segment at least one frame, after the previous one
    prev_stop = 0
    for k in range(m):
        start[k] = max(start[k], prev_stop)
        stop[k] = max(stop[k], start[k] + 1)
        prev_stop = stop[k]
    # backward: nothing past the end
    next_start = n_out
    for k in range(m - 1, -1, -1):
        stop[k] = min(stop[k], next_start)
        start[k] = min(start[k], stop[k] - 1)
        next_start = start[k]
    out["start"], out["stop"] = start, stop
    return out


def apply_speed(stream: GestureStream, factor: float, wobble=()) -> GestureStream:
    """The stream played at rate ``factor`` with the log-rate ``wobble`` (see module doc)."""
    if stream.n_frames < 2:
        return stream
    c = warp_indices(stream, factor, wobble)
    n = stream.n_frames
    i0 = np.minimum(np.floor(c).astype(np.int64), n - 2)
    frac = (c - i0)[:, None]
    held = np.floor(c).astype(np.int64)
    poses = {}
    for key in ("head", "left", "right"):
        pose = getattr(stream, key).astype(np.float64)
        p = pose[i0, :3] * (1.0 - frac) + pose[i0 + 1, :3] * frac
        q = slerp_frames(pose[:, 3:], c)
        poses[key] = np.concatenate([p, q], axis=1)
    segments = warp_segments(stream.segments, held)
    t = stream.t[0] + np.arange(c.shape[0], dtype=np.float64) / stream.fps
    warped = stream.replace(
        t=t,
        tracked=stream.tracked[held],
        button=stream.button[held],
        frame_flags=None if stream.frame_flags is None else stream.frame_flags[held],
        label=np.zeros(c.shape[0], np.int8),
        progress=np.zeros(c.shape[0], np.float32),
        **poses,
    )
    return warped.with_segments(segments)


def speed(stream: GestureStream, rng: np.random.Generator, cfg: dict[str, Any] | None = None):
    """Draw a factor and ``components`` wobble sinusoids from the config and apply them."""
    c = section("speed", cfg)
    n = int(c["components"])
    wobble = np.column_stack(
        [
            uniform(rng, c["wobble"], (n,)),
            uniform(rng, c["wobble_hz"], (n,)),
            uniform(rng, (0.0, 2.0 * np.pi), (n,)),
        ]
    )
    params = {"factor": rounded(uniform(rng, c["factor"])), "wobble": rounded(wobble.reshape(n, 3))}
    return apply_speed(stream, **params), params
