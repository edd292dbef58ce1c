"""Tiny datasets for the trainers' tests, made without torch (the Train page's tests use them too)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from touche.data import Dataset, MocapClip
from touche.skeleton import default_skeleton
from trainers.gesture.toy import toy_stream


def make_gestures(path, n_streams: int = 4, n_gestures: int = 4):
    """A gestures file of toy streams (``trainers.gesture.toy``)."""
    with Dataset.create(path, "gestures") as ds:
        for i in range(n_streams):
            ds.write_stream(toy_stream(f"toy{i}", seed=i, n_gestures=n_gestures))
    return path


# --- a tiny fixture with a known answer: the character's blade meets the attacker's tip ------
def _blocking_clip(name: str, rng: np.random.Generator, n: int = 45) -> MocapClip:
    sk = default_skeleton()
    rest = sk.rest_positions()
    t = np.arange(n) / 30.0
    # the attack: the player's tip sweeps across the region in front of the character
    a = np.array([rng.uniform(-0.5, 0.5), rng.uniform(0.9, 1.9), 0.6])
    b = np.array([rng.uniform(-0.5, 0.5), rng.uniform(0.7, 1.7), 0.6])
    s = np.clip((t - 0.3) / 0.8, 0, 1)[:, None]
    tip = a + (b - a) * (s * s * (3 - 2 * s))
    opp = np.stack([tip, tip + np.array([0.1, 0.3, 0.95])], axis=1)
    # the block: hands move towards the attack's midpoint, blade across the attack's path
    mid = (a + b) / 2
    ease = np.clip(t / 0.6, 0, 1)[:, None]
    ease = ease * ease * (3 - 2 * ease)
    guard = np.array([0.0, 1.1, 0.35])
    hands = guard + ease * (np.array([mid[0] * 0.5, mid[1] * 0.6 + 0.2, 0.4]) - guard)
    d = ease * (mid - hands) / np.linalg.norm(mid - hands, axis=1, keepdims=True) + (1 - ease) * np.array([0.0, 0.8, 0.6])
    d = d / np.linalg.norm(d, axis=1, keepdims=True)  # once raised, the blade passes through the midpoint
    sword = np.stack([hands + d, hands], axis=1)
    pos = np.repeat(rest[None], n, axis=0)
    sway = 0.03 * np.sin(2 * np.pi * 0.5 * t + rng.uniform(0, 6))
    pos[:, 1:, 0] += sway[:, None]
    for side, hand_off in (("left", np.array([0.0, -0.08, 0.0])), ("right", np.array([0.0, 0.0, 0.0]))):
        sh = pos[:, sk.index(f"{side}_arm")]
        hand = hands + hand_off
        pos[:, sk.index(f"{side}_hand")] = hand
        pos[:, sk.index(f"{side}_forearm")] = (sh + hand) / 2 + np.array([0.0, -0.1, 0.0])
    yaw = 0.3 * mid[0] * ease[:, 0]
    rot = Rotation.from_euler("y", np.repeat(yaw, sk.n_joints)[:, None]).as_quat().reshape(n, sk.n_joints, 4)
    return MocapClip(name, t, pos, rot, sword, opp, kind="defence", source="fixture")


def make_mocap(path, n_clips: int = 12, seed: int = 0):
    rng = np.random.default_rng(seed)
    with Dataset.create(path, "mocap") as ds:
        ds.write_skeleton(default_skeleton())
        for i in range(n_clips):
            ds.write_clip(_blocking_clip(f"defence_{i:02d}", rng))
    return path
