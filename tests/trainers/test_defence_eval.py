"""Pieces of the defence evaluation with known answers: attack detection, contact frames, stability."""

from __future__ import annotations

import numpy as np

from touche.data import MocapClip
from touche.skeleton import default_skeleton
from trainers.defence.evaluate import attack_windows, blade_distance, contact_frames, detect_attacks


def _opponent(n: int, strikes: list[tuple[int, int]]) -> np.ndarray:
    """A blade that rests, then sweeps 0.1 m a frame (3 m/s) during each [a, b)."""
    tip = np.zeros((n, 3))
    x = 0.0
    for i in range(1, n):
        if any(a <= i < b for a, b in strikes):
            x += 0.1
        tip[i, 0] = x
    return np.stack([tip, tip + [0.0, 0.0, 1.0]], axis=1)


def test_detects_attacks_from_the_attackers_speed():
    opp = _opponent(200, [(20, 40), (44, 50), (100, 130), (170, 172)])
    # the short pause at 40..44 is inside one attack; the 2-frame twitch at 170 is no attack
    assert detect_attacks(opp, 30.0) == [(19, 49), (99, 129)]
    assert detect_attacks(opp[:1], 30.0) == [] and detect_attacks(np.zeros((50, 2, 3)), 30.0) == []


def _clip(opp: np.ndarray, sword: np.ndarray, attrs=None) -> MocapClip:
    n, sk = len(opp), default_skeleton()
    pos = np.repeat(sk.rest_positions()[None], n, axis=0)
    rot = np.tile([0.0, 0, 0, 1], (n, sk.n_joints, 1))
    return MocapClip("c", np.arange(n) / 30.0, pos, rot, sword, opp, attrs=attrs or {})


def test_windows_and_contacts_from_strikes_or_detected():
    opp = _opponent(120, [(20, 40), (70, 90)])
    sword = np.repeat(np.array([[[1.0, 0.5, 0.5], [1.0, -0.5, 0.5]]]), 120, axis=0)  # crossed by the tip at x = 1
    clip = _clip(opp, sword)
    wins, source = attack_windows(clip)
    assert source == "detected" and wins == [(19, 39), (69, 89)]
    d = blade_distance(sword, opp)
    frames = contact_frames(clip, wins, d)
    assert frames[0] is not None and abs(opp[frames[0], 0, 0] - 1.0) < 0.11 and frames[1] is None  # the 2nd sweeps 2..4 m
    strikes = [{"start": 5, "end": 30, "contact": 12}]
    clip = _clip(opp, sword, {"strikes": strikes})
    assert attack_windows(clip) == ([(5, 31)], "strikes")
    assert contact_frames(clip, [(5, 31)], d) == [12]
