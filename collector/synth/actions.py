"""Attack, walk and idle clips of the procedural fighter (defence clips: ``defence.py``).

An attack of class k sweeps the character's blade along the class direction as the player
sees it (+X is the player's right): wound up on the opposite side, the blade rotates through
pointing at the player to follow through along the direction. A walk steps towards the
opponent (+Z) with planted feet and swinging ones, the sword in guard. Idle holds the guard
with breathing, weight shifts and changes of guard.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

from collector.synth.body import PoseTrack, solve_body
from collector.synth.kinematics import interpolate_keys, smoothstep5, unit
from collector.synth.motion import (
    FPS,
    character_guard,
    class_direction,
    fighting_stance,
    guard_track,
    opponent_blade,
    opponent_guard,
    slerp_vectors,
    sway,
)
from touche.data import MocapClip
from touche.skeleton import Skeleton

SOURCE = "collector.synth (procedural fighter)"


def _static_track(stance, n: int, hilt: np.ndarray, blade: np.ndarray, look: np.ndarray, rng) -> PoseTrack:
    return PoseTrack(
        ankles=np.tile(stance.ankles, (n, 1, 1)),
        foot_yaw=np.tile(stance.foot_yaw, (n, 1)),
        foot_pitch=np.zeros((n, 2)),
        hilt=hilt,
        blade_dir=blade,
        look=look,
        heading=np.zeros(n),
        torso_add=np.column_stack([sway(rng, n, 0.01, (0.2, 0.3), 1), sway(rng, n, 0.02, dims=3)]),
    )


def _clip(name, body, opp, kind, direction=0, attrs=None) -> MocapClip:
    n = body.joint_pos.shape[0]
    return MocapClip(
        name=name,
        t=np.arange(n) / FPS,
        joint_pos=body.joint_pos,
        joint_rot=body.joint_rot,
        sword=body.sword,
        opponent_sword=opp,
        fps=FPS,
        kind=kind,
        direction=direction,
        source=SOURCE,
        attrs=attrs or {},
    )


def attack_clip(skeleton: Skeleton, rng: np.random.Generator, name: str, k: int) -> MocapClip:
    """One attack of class ``k``: guard, wind-up, strike, follow-through, back to guard."""
    stance = fighting_stance(skeleton, rng)
    guard = character_guard(rng)
    og = opponent_guard(rng)
    n_guard, n_wind = int(rng.integers(15, 30)), int(rng.integers(10, 16))
    n_strike, n_follow = int(rng.integers(8, 13)), int(rng.integers(5, 9))
    n_recover, n_end = int(rng.integers(16, 24)), int(rng.integers(10, 20))
    t_w, t_s = n_guard, n_guard + n_wind
    t_e = t_s + n_strike
    t_f = t_e + n_follow
    t_r = t_f + n_recover
    n = t_r + n_end

    d3 = class_direction(k)
    centre = np.array([rng.uniform(-0.08, 0.05), rng.uniform(1.15, 1.35), rng.uniform(0.38, 0.48)])
    reach = rng.uniform(0.22, 0.32)
    a0, a1 = rng.uniform(0.25, 0.45), rng.uniform(2.1, 2.4)

    def blade_at(alpha):
        alpha = np.atleast_1d(alpha)
        return unit(np.cos(alpha)[:, None] * -d3 + np.sin(alpha)[:, None] * np.array([0.0, 0.0, 1.0]))

    start_h = centre - reach * d3 + np.array([0.0, 0.0, -0.08])
    end_h = centre + reach * d3 + np.array([0.0, 0.0, 0.05])
    hilt, blade = guard_track(guard, n, rng)
    # wind-up: guard -> start
    fr = np.arange(t_w, t_s + 1)
    w = smoothstep5((fr - t_w) / (t_s - t_w))
    hilt[fr] = hilt[t_w] * (1 - w[:, None]) + start_h * w[:, None]
    blade[fr] = slerp_vectors(np.tile(blade[t_w], (len(fr), 1)), np.tile(blade_at(a0)[0], (len(fr), 1)), w)
    # strike and follow-through: the hilt sweeps with a forward bulge, the blade rotates
    fr = np.arange(t_s, t_f + 1)
    tau = (fr - t_s) / (t_f - t_s)
    w = smoothstep5(tau)
    bulge = 0.12 * np.sin(np.pi * w)[:, None] * np.array([0.0, 0.0, 1.0])
    hilt[fr] = start_h * (1 - w[:, None]) + end_h * w[:, None] + bulge
    blade[fr] = blade_at(a0 + (a1 - a0) * w)
    # recover to the guard
    fr = np.arange(t_f, t_r + 1)
    w = smoothstep5((fr - t_f) / (t_r - t_f))
    from_h, from_b = hilt[t_f].copy(), blade[t_f].copy()
    hilt[fr] = from_h * (1 - w[:, None]) + hilt[fr] * w[:, None]
    blade[fr] = slerp_vectors(np.tile(from_b, (len(fr), 1)), blade[fr], w)

    o_hilt, o_dir = guard_track(og, n, rng, hilt_amp=0.02, dir_amp=0.05)
    opp = opponent_blade(o_hilt, o_dir)
    look = np.tile(og.hilt + np.array([0.0, 0.35, 0.25]), (n, 1))
    body = solve_body(skeleton, _static_track(stance, n, hilt, blade, look, rng))
    # the hit: the frame where the blade points most directly at the player (+Z)
    hit = t_s + int(np.argmax(blade[t_s : t_f + 1, 2]))
    return _clip(name, body, opp, "attack", k, {"strike": {"start": t_w, "hit": hit, "end": t_r}})


def _walk_steps(start: np.ndarray, final: np.ndarray, stride: float) -> list[tuple[int, np.ndarray]]:
    """(foot, landing) of each step from the (2, 3) ankles ``start`` to ``final``."""
    # alternate steps: the back foot (right) first, each landing a stride ahead of the other
    steps: list[tuple[int, np.ndarray]] = []
    cur = start.copy()
    foot = 1
    while True:
        other = 1 - foot
        land = np.array([final[foot, 0], cur[foot, 1], cur[other, 2] + stride])
        if land[2] >= final[foot, 2] - 0.05:
            break
        steps.append((foot, land))
        cur[foot] = land
        foot = other
    # finishing steps: each foot to its final place, the one further behind first
    order = sorted((0, 1), key=lambda i: cur[i, 2] - final[i, 2])
    for f in order:
        steps.append((f, final[f].copy()))
        cur[f] = final[f]
    return steps


def _step_feet(start: np.ndarray, steps: list[tuple[int, np.ndarray]], n: int, n_start: int, n_step: int,
               n_double: int) -> tuple[np.ndarray, np.ndarray, int]:
    """(T, 2, 3) ankles and (T, 2) toe pitch over the steps, and the frame the last one ends."""
    ankles = np.tile(start, (n, 1, 1))
    pitch = np.zeros((n, 2))
    pos = start.copy()
    t = n_start
    for f, land in steps:
        fr = np.arange(t, t + n_step + 1)
        tau = (fr - t) / n_step
        w = smoothstep5(tau)
        path = pos[f] * (1 - w[:, None]) + land * w[:, None]
        path[:, 1] += 0.09 * np.sin(np.pi * tau) * min(1.0, float(np.linalg.norm(land - pos[f])) / 0.3)
        ankles[fr, f] = path
        pitch[fr, f] = 0.25 * np.sin(2 * np.pi * tau)
        ankles[t + n_step + 1 :, f] = land
        pos[f] = land
        t += n_step + n_double
    return ankles, pitch, t


def walk_clip(skeleton: Skeleton, rng: np.random.Generator, name: str) -> MocapClip:
    """Walk towards the opponent (+Z) from 1.5-3.5 m away and stop in the fighting stance."""
    stance = fighting_stance(skeleton, rng)
    guard = character_guard(rng)
    distance = rng.uniform(1.5, 3.5)
    og = opponent_guard(rng, distance_z=distance)
    stride = rng.uniform(0.38, 0.5)
    n_step, n_double = int(rng.integers(13, 18)), int(rng.integers(3, 6))
    n_start, n_end = int(rng.integers(10, 20)), int(rng.integers(20, 35))
    feet = stance.ankles.copy()
    steps = _walk_steps(feet, stance.ankles + np.array([0.0, 0.0, distance]), stride)
    n = n_start + len(steps) * (n_step + n_double) + n_end
    ankles, pitch, t = _step_feet(feet, steps, n, n_start, n_step, n_double)
    fr_all = np.arange(n)
    # the pelvis glides at a steady pace while the feet step (the root, between them, does not)
    glide = gaussian_filter1d(ankles[:, :, 2].mean(axis=1), sigma=0.6 * n_step, mode="nearest")
    mid = ankles.mean(axis=1)
    root = np.column_stack([mid[:, 0], np.zeros(n), mid[:, 2]])
    body_fwd = glide - mid[:, 2]
    g_hilt, g_blade = guard_track(guard, n, rng, hilt_amp=0.02)
    moving = np.interp(fr_all, [0, n_start, n_start + 5, t - 5, t], [0, 0, 1, 1, 0])
    hilt = (
        root
        + np.column_stack([np.zeros((n, 2)), body_fwd])
        + g_hilt
        + np.column_stack([np.zeros(n), -0.03 * moving, 0.05 * moving])
    )
    o_hilt, o_dir = guard_track(og, n, rng, hilt_amp=0.02, dir_amp=0.05)
    opp = opponent_blade(o_hilt, o_dir)
    track = PoseTrack(
        ankles=ankles,
        foot_yaw=np.tile(stance.foot_yaw, (n, 1)) * (1 - moving[:, None]),
        foot_pitch=pitch,
        hilt=hilt,
        blade_dir=g_blade,
        look=np.tile(og.hilt + np.array([0.0, 0.4, 0.3]), (n, 1)),
        heading=np.zeros(n),
        torso_add=np.column_stack([np.zeros(n), 0.08 * moving, np.zeros((n, 2))]),
        pelvis_add=np.column_stack(
            [interpolate_keys(fr_all, _sway_keys(steps, n_start, n_step, n_double, n)), np.zeros(n), body_fwd]
        ),
    )
    body = solve_body(skeleton, track)
    return _clip(name, body, opp, "walk", 0, {"distance_m": round(float(distance), 3)})


def _sway_keys(steps, n_start, n_step, n_double, n):
    """Pelvis shifts over the stance foot while the other swings (left foot is +X)."""
    keys = [(0, np.array([0.0]))]
    t = n_start
    for f, _ in steps:
        shift = -0.03 if f == 0 else 0.03  # swinging the left foot: weight on the right (-X)
        keys.append((t + n_step // 2, np.array([shift])))
        t += n_step + n_double
    keys.append((t, np.array([0.0])))
    keys.append((n - 1, np.array([0.0])))
    return keys


def idle_clip(skeleton: Skeleton, rng: np.random.Generator, name: str, seconds: float) -> MocapClip:
    """The guard held: breathing, weight shifts, a change of guard every few seconds."""
    stance = fighting_stance(skeleton, rng)
    og = opponent_guard(rng)
    n = int(round(seconds * FPS))
    frames = np.arange(n)
    hilt_keys, blade_keys = [], []
    f = 0
    while f < n:
        g = character_guard(rng)
        hilt_keys += [(f, g.hilt), (min(n - 1, f + int(rng.integers(30, 90))), g.hilt)]
        blade_keys += [(f, g.blade), (hilt_keys[-1][0], g.blade)]
        f = hilt_keys[-1][0] + int(rng.integers(15, 30))
    hilt = interpolate_keys(frames, hilt_keys) + sway(rng, n, 0.015)
    kf = np.array([k for k, _ in blade_keys], dtype=np.float64)
    kv = np.stack([v for _, v in blade_keys])
    i = np.clip(np.searchsorted(kf, frames, side="right") - 1, 0, len(kf) - 1)
    j = np.minimum(i + 1, len(kf) - 1)
    w = np.where(j > i, smoothstep5((frames - kf[i]) / np.maximum(kf[j] - kf[i], 1)), 0.0)
    blade = unit(slerp_vectors(kv[i], kv[j], w) + sway(rng, n, 0.04))
    o_hilt, o_dir = guard_track(og, n, rng, hilt_amp=0.03, dir_amp=0.08)
    opp = opponent_blade(o_hilt, o_dir)
    look = opp[:, 0] * 0.5 + (og.hilt + np.array([0.0, 0.4, 0.3])) * 0.5
    track = _static_track(stance, n, hilt, blade, look, rng)
    track.pelvis_add = np.column_stack([sway(rng, n, 0.03, (0.05, 0.15), 1), np.zeros((n, 2))])
    body = solve_body(skeleton, track)
    return _clip(name, body, opp, "idle", 0)
