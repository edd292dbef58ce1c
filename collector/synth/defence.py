"""Defence clips: the opponent strikes from the 8 directions, the character blocks each strike.

For each strike: a direction class k and a target point C in the interaction region are drawn.
The character's block is a deterministic function of them (plus a little drawn variety): the
blade is put across the plane the incoming blade sweeps (its direction is the plane's normal,
tip up for high strikes, down for low ones, rotated a little about the travel direction), with
C at a drawn fraction of its length. The character starts moving as soon as the opponent winds
up (a 0.1 s reaction), arrives two frames before contact, holds, and returns to guard.

The opponent's blade is then built around the character's *solved* blade, so contact is
exact whatever the IK could reach: at the contact frame the opponent's blade passes
``CONTACT_GAP_M`` from the contact point on the character's blade (blades have a thickness),
sweeping in its plane along the class direction from a wound-up start; after contact it
recoils and retracts to its guard.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from collector.synth.body import BLADE_M, PoseTrack, solve_body
from collector.synth.kinematics import interpolate_keys, perpendicular, rep, smoothstep5, unit
from collector.synth.motion import (
    FPS,
    OPPONENT_BLADE_M,
    REGION_CENTRE,
    REGION_SIZE,
    STRIKE_Y_RANGE,
    character_guard,
    class_direction,
    fighting_stance,
    guard_track,
    opponent_blade,
    opponent_guard,
    rotate_about,
    slerp_vectors,
    sway,
)
from touche.data import MocapClip
from touche.skeleton import Skeleton

CONTACT_GAP_M = 0.008
REACTION_FRAMES = 3
ARRIVE_BEFORE = 2
HOLD_AFTER = 4
# where the right hand can put the hilt (root frame): block keys are clamped into this box
HILT_BOX = (np.array([-0.60, 0.60, 0.15]), np.array([0.30, 1.85, 0.55]))


def block_for(k: int, target: np.ndarray, rng: np.random.Generator) -> dict[str, Any]:
    """The block of a strike of class ``k`` at ``target``: the hilt key and blade direction."""
    d3 = class_direction(k)
    hands = nominal_opponent_hands(target)
    u = unit(target - hands)
    n = unit(np.cross(u, d3))
    # tip away from the body (forward), to the left for vertical strikes, up for high ones
    pref = np.array([0.2, 0.4 if target[1] > 0.85 else -0.4, 1.0])
    v = n if float(n @ pref) >= 0 else -n
    v = rotate_about(v, d3, rng.uniform(-0.25, 0.25))
    r = rng.uniform(0.35, 0.6)
    hilt = np.clip(target - r * BLADE_M * v, *HILT_BOX)
    return {"hilt": hilt, "blade": unit(v), "fraction": r}


def nominal_opponent_hands(target: np.ndarray) -> np.ndarray:
    """Where the player's hands are at contact: in front of them, following the target a bit."""
    return np.array([0.3 * target[0], np.clip(0.85 + 0.3 * target[1], 0.75, 1.5), 1.38])


def _draw_target(rng: np.random.Generator) -> np.ndarray:
    lo = REGION_CENTRE - REGION_SIZE / 2
    hi = REGION_CENTRE + REGION_SIZE / 2
    return np.array([rng.uniform(lo[0], hi[0]), rng.uniform(*STRIKE_Y_RANGE), rng.uniform(lo[2], hi[2])])


def defence_clip(
    skeleton: Skeleton, rng: np.random.Generator, name: str, seconds: float, directions: list[int]
) -> MocapClip:
    """One continuous defence clip of about ``seconds`` with strikes of the given classes in turn."""
    stance = fighting_stance(skeleton, rng)
    guard = character_guard(rng)
    og = opponent_guard(rng)
    n_total = int(round(seconds * FPS))

    # --- the schedule of strikes ---------------------------------------------------------------
    strikes: list[dict[str, Any]] = []
    f = int(rng.integers(20, 40))
    di = 0
    while True:
        n_wind = int(rng.integers(9, 16))
        n_strike = int(rng.integers(8, 15))
        n_recoil = 6
        n_retract = int(rng.integers(12, 19))
        n_return = int(rng.integers(14, 21))
        tw = f
        t0 = tw + n_wind
        tc = t0 + n_strike
        end = max(tc + n_recoil + n_retract, tc + HOLD_AFTER + n_return)
        if end + 10 > n_total:
            break
        k = directions[di % len(directions)]
        di += 1
        target = _draw_target(rng)
        strikes.append(
            {
                "direction": int(k),
                "windup": tw,
                "start": t0,
                "contact": tc,
                "recoil_end": tc + n_recoil,
                "retract_end": tc + n_recoil + n_retract,
                "return_end": tc + HOLD_AFTER + n_return,
                "target": target,
                "block": block_for(k, target, rng),
                "sweep_m": rng.uniform(0.18, 0.35),
                "sweep_rad": rng.uniform(0.6, 1.1),
            }
        )
        f = end + int(rng.integers(4, 34))
    n = n_total

    # --- the character's driving tracks -------------------------------------------------------
    frames = np.arange(n)
    hilt_keys: list[tuple[int, np.ndarray]] = [(0, guard.hilt)]
    dir_keys: list[tuple[int, np.ndarray]] = [(0, guard.blade)]
    for s in strikes:
        b = s["block"]
        for key_frame, h, v in (
            (s["windup"] + REACTION_FRAMES, guard.hilt, guard.blade),
            (s["contact"] - ARRIVE_BEFORE, b["hilt"], b["blade"]),
            (s["contact"] + HOLD_AFTER, b["hilt"], b["blade"]),
            (s["return_end"], guard.hilt, guard.blade),
        ):
            hilt_keys.append((key_frame, h))
            dir_keys.append((key_frame, v))
    hilt = interpolate_keys(frames, hilt_keys)
    blade = _interpolate_dirs(frames, dir_keys)
    # idle sway only away from contacts: the blocks themselves are held still
    still = _hold_mask(n, strikes)
    hilt_sway, dir_sway = guard_track(guard, n, rng)
    hilt = hilt + (hilt_sway - guard.hilt) * (1 - still)[:, None]
    blade = unit(blade + (dir_sway - guard.blade) * (1 - still)[:, None])
    track = PoseTrack(
        ankles=np.broadcast_to(stance.ankles, (n, 2, 3)).copy(),
        foot_yaw=np.broadcast_to(stance.foot_yaw, (n, 2)).copy(),
        foot_pitch=np.zeros((n, 2)),
        hilt=hilt,
        blade_dir=blade,
        look=np.broadcast_to(og.hilt + 0.6 * og.blade, (n, 3)).copy(),
        heading=np.zeros(n),
        torso_add=np.column_stack([sway(rng, n, 0.01, (0.2, 0.3), 1), sway(rng, n, 0.02, dims=3)]),
    )
    body = solve_body(skeleton, track)

    # --- the opponent's blade, built around the solved blocks ---------------------------------
    o_hilt, o_dir = guard_track(og, n, rng, hilt_amp=0.02, dir_amp=0.05)
    for s in strikes:
        _strike_opponent(s, body.sword, o_hilt, o_dir)
    opp = opponent_blade(o_hilt, o_dir)
    # the head follows the opponent's tip with a little lag
    tip = opp[:, 0]
    lag = np.concatenate([np.repeat(tip[:1], 4, axis=0), tip[:-4]])
    track.look = 0.5 * lag + 0.5 * (og.hilt + 0.5 * og.blade)
    body = solve_body(skeleton, track)

    info = [
        {
            "direction": s["direction"],
            "windup": s["windup"],
            "start": s["start"],
            "contact": s["contact"],
            "end": s["retract_end"],
            "target": [round(float(x), 4) for x in s["target"]],
            "contact_point": [round(float(x), 4) for x in s["contact_point"]],
        }
        for s in strikes
    ]
    return MocapClip(
        name=name,
        t=np.arange(n) / FPS,
        joint_pos=body.joint_pos,
        joint_rot=body.joint_rot,
        sword=body.sword,
        opponent_sword=opp,
        fps=FPS,
        kind="defence",
        direction=0,
        source="collector.synth (procedural fighter)",
        attrs={"strikes": info, "contacts": [s["contact"] for s in strikes]},
    )


def _interpolate_dirs(frames: np.ndarray, keys: list[tuple[int, np.ndarray]]) -> np.ndarray:
    kf = np.array([k for k, _ in keys], dtype=np.float64)
    kv = np.stack([unit(v) for _, v in keys])
    i = np.clip(np.searchsorted(kf, frames, side="right") - 1, 0, len(kf) - 1)
    j = np.minimum(i + 1, len(kf) - 1)
    span = np.maximum(kf[j] - kf[i], 1e-9)
    w = np.where(j > i, smoothstep5((frames - kf[i]) / span), 0.0)
    return slerp_vectors(kv[i], kv[j], w)


def _hold_mask(n: int, strikes: list[dict[str, Any]]) -> np.ndarray:
    """1 while a block is approached and held, easing back to 0 around it."""
    m = np.zeros(n)
    f = np.arange(n, dtype=np.float64)
    for s in strikes:
        a, b = s["windup"] + REACTION_FRAMES, s["contact"] - ARRIVE_BEFORE
        c, d = s["contact"] + HOLD_AFTER, s["return_end"]
        up = smoothstep5((f - a) / max(b - a, 1))
        down = 1 - smoothstep5((f - c) / max(d - c, 1))
        m = np.maximum(m, np.where(f < c, up, down) * (f >= a) * (f <= d))
    return m


def _strike_opponent(s: dict[str, Any], sword: np.ndarray, o_hilt: np.ndarray, o_dir: np.ndarray) -> None:
    """Write one strike into the opponent's tracks (in place), through the solved block."""
    k, tc = s["direction"], s["contact"]
    d3 = class_direction(k)
    tip_d, hilt_d = sword[tc, 0].astype(np.float64), sword[tc, 1].astype(np.float64)
    # contact where the solved blade passes closest to the target (inside its middle part)
    axis = tip_d - hilt_d
    frac = float(np.clip((s["target"] - hilt_d) @ axis / (axis @ axis), 0.2, 0.95))
    p = hilt_d + frac * axis
    s["contact_point"] = p
    hands = nominal_opponent_hands(p)
    u = unit(p - hands)
    m = perpendicular(d3, u, np.array([0.0, 1.0, 0.0]))  # how the contact point moves
    n_axis = unit(np.cross(u, m))
    frac = float(np.clip(np.linalg.norm(p - hands) / OPPONENT_BLADE_M, 0.35, 0.9))
    hilt_c = p - frac * OPPONENT_BLADE_M * u - CONTACT_GAP_M * m
    hilt_0 = hilt_c - s["sweep_m"] * m
    dir_0 = rotate_about(u, n_axis, -s["sweep_rad"])

    tw, t0 = s["windup"], s["start"]
    # wind-up: from the guard at tw to the wound-up start at t0 (minimum jerk)
    fr = np.arange(tw, t0 + 1)
    w = smoothstep5((fr - tw) / max(t0 - tw, 1))
    start_h, start_d = o_hilt[tw].copy(), o_dir[tw].copy()
    o_hilt[fr] = start_h * (1 - w[:, None]) + hilt_0 * w[:, None]
    o_dir[fr] = slerp_vectors(rep(start_d, len(fr)), rep(dir_0, len(fr)), w)
    # the strike: accelerating sweep in its plane, still moving at contact
    fr = np.arange(t0, tc + 1)
    tau = (fr - t0) / max(tc - t0, 1)
    phi = 2 * tau**2 - tau**3
    o_hilt[fr] = hilt_0 + (hilt_c - hilt_0) * phi[:, None]
    o_dir[fr] = rotate_about(rep(u, len(fr)), n_axis, -s["sweep_rad"] * (1 - phi))
    # recoil: bounce back a little along the travel direction
    re = s["recoil_end"]
    fr = np.arange(tc, re + 1)
    w = smoothstep5((fr - tc) / max(re - tc, 1))
    o_hilt[fr] = hilt_c - 0.06 * m * np.sin(np.pi / 2 * w)[:, None]
    o_dir[fr] = rotate_about(rep(u, len(fr)), n_axis, -0.15 * np.sin(np.pi / 2 * w))
    # retract to the guard
    rt = s["retract_end"]
    fr = np.arange(re, rt + 1)
    w = smoothstep5((fr - re) / max(rt - re, 1))
    from_h, from_d = o_hilt[re].copy(), o_dir[re].copy()
    o_hilt[fr] = from_h * (1 - w[:, None]) + o_hilt[fr] * w[:, None]
    o_dir[fr] = slerp_vectors(rep(from_d, len(fr)), o_dir[fr], w)
