"""Collision: blocks, hits once per strike, a block stopping a hit, the compiled query's twin."""

from __future__ import annotations

import numpy as np
import pytest

from touche.geometry import closest_points_segments
from touche.runtime.collision import CollisionConfig, CollisionDetector, SwingTracker
from touche.runtime.kernels import HAVE_NUMBA, segment_capsules, segment_capsules_numpy
from touche.skeleton import default_skeleton

SK = default_skeleton()
POSE = SK.rest_positions()  # the character stands at the origin, arms out to the sides
SWORD_AWAY = np.array([[0.5, 0.3, -0.6], [0.5, 0.3, -1.4]])  # the character's blade, behind it, far down
HEAD = np.array([0.0, 1.63, 1.75])
TRACKED = np.array([HEAD, HEAD + [-0.2, -0.5, -0.3], HEAD + [0.2, -0.5, -0.3]])  # head, left, right


def identity(p):
    return np.asarray(p, np.float64)


def horizontal_sweep(y: float, z_from: float, z_to: float, n: int):
    """A player's blade at height ``y``, across the body (along X), moving from ``z_from`` to ``z_to``."""
    for z in np.linspace(z_from, z_to, n):
        yield np.array([[-0.5, y, z], [0.5, y, z]])


def run(det: CollisionDetector, blades, sword=SWORD_AWAY, attack_id=None, frame0: int = 0):
    events, hits = [], 0
    parts = det.player_capsules(TRACKED)
    for k, blade in enumerate(blades):
        ev, hit = det.step((frame0 + k) / 90, frame0 + k, POSE, sword, blade, parts, attack_id, identity)
        events += ev
        hits += hit
    return events, hits


def still(blade, n=40):
    return [blade] * n


@pytest.mark.parametrize("compiled", [False, pytest.param(True, marks=pytest.mark.skipif(not HAVE_NUMBA, reason="no numba"))])
def test_segment_capsules_compiled_equals_the_numpy_twin_and_the_geometry(compiled):
    rng = np.random.default_rng(0)
    for _ in range(200):
        p, q = rng.normal(size=3), rng.normal(size=3)
        a, b = rng.normal(size=(7, 3)), rng.normal(size=(7, 3))
        if rng.random() < 0.1:
            b[2] = a[2]  # a degenerate capsule (a ball)
        r = rng.uniform(0, 0.3, 7)
        i, c, s, u = segment_capsules(p, q, a, b, r, compiled=compiled)
        j, c2, s2, u2 = segment_capsules_numpy(p, q, a, b, r)
        _, _, d = closest_points_segments(p[None], q[None], a, b)
        assert i == j == int(np.argmin(d - r))
        assert c == pytest.approx(c2, abs=1e-9) and c == pytest.approx(float(np.min(d - r)), abs=1e-9)
        np.testing.assert_allclose([s, u], [s2, u2], atol=1e-6)


def test_swing_tracker_hysteresis():
    tr = SwingTracker(on_speed=2.0, off_speed=1.0, off_frames=3)
    seq = [0.5, 2.5, 1.5, 0.5, 0.5, 1.2, 0.5, 0.5, 0.5, 3.0]
    out = [tr.update(v) for v in seq]
    assert [k for k, (s, _) in enumerate(out) if s] == [1, 9]
    assert [k for k, (_, e) in enumerate(out) if e] == [8]
    assert tr.count == 2


def test_a_strike_through_the_body_hits_once():
    det = CollisionDetector(SK)
    blades = still(next(horizontal_sweep(1.2, 1.0, 1.0, 1)), 5) + list(horizontal_sweep(1.2, 1.0, -0.4, 30)) \
        + still(np.array([[-0.5, 1.2, -0.4], [0.5, 1.2, -0.4]]), 40)
    events, hits = run(det, blades)
    hit_events = [e for e in events if e["type"] == "hit"]
    assert hits == 1 and len(hit_events) == 1
    h = hit_events[0]
    assert h["attacker"] == "player" and h["target"] in ("spine2", "spine1", "left_arm", "right_arm", "left_shoulder", "right_shoulder")
    assert h["relative_speed"] == pytest.approx(1.4 / 29 * 90, rel=0.05)  # the blade's speed; the body stands still
    assert -0.5 <= h["point"][0] <= 0.5 and h["point"][1] == pytest.approx(1.2, abs=1e-6)
    strikes = [e for e in events if e["type"] == "strike"]
    assert [s["outcome"] for s in strikes] == ["hit"]


def test_a_block_stops_the_hit_behind_it():
    """The character's blade stands across the path in front of the body: the strike is blocked
    and does not hit the body behind, although the blade goes on through it."""
    guard = np.array([[0.0, 1.6, 0.45], [0.0, 0.9, 0.45]])  # vertical, 45 cm in front of the chest
    det = CollisionDetector(SK)
    blades = still(np.array([[-0.5, 1.2, 1.0], [0.5, 1.2, 1.0]]), 5) + list(horizontal_sweep(1.2, 1.0, -0.4, 30)) \
        + still(np.array([[-0.5, 1.2, -0.4], [0.5, 1.2, -0.4]]), 40)
    events, hits = run(det, blades, sword=guard)
    assert hits == 0
    assert not [e for e in events if e["type"] == "hit"]
    blocks = [e for e in events if e["type"] == "block"]
    assert len(blocks) == 1 and blocks[0]["attacker"] == "player"
    assert blocks[0]["point"][2] == pytest.approx(0.45, abs=0.06)
    assert [s["outcome"] for s in events if s["type"] == "strike"] == ["blocked"]


def test_near_misses_are_unblocked_far_ones_missed():
    """A strike passing 5 cm in front of the chest reached the character unblocked; one 60 cm
    away missed."""
    det = CollisionDetector(SK, CollisionConfig(reach_m=0.1))
    chest_front = 0.15 + 0.02 + 0.05  # spine2 radius + blade radius + 5 cm
    near = [np.array([[-0.5, 1.3, z], [0.5, 1.3, z]]) for z in np.r_[np.linspace(1.0, chest_front, 20), [chest_front] * 40]]
    events, _ = run(det, near)
    far = [np.array([[-0.5, 1.3, z], [0.5, 1.3, z]]) for z in np.r_[np.linspace(1.6, 0.75, 20), [0.75] * 40]]
    events2, _ = run(CollisionDetector(SK), far, frame0=100)
    assert [e["outcome"] for e in events if e["type"] == "strike"] == ["unblocked"]
    assert [e["outcome"] for e in events2 if e["type"] == "strike"] == ["missed"]


def test_the_characters_attack_hits_the_player_once_and_a_parry_stops_it():
    # the character's blade sweeps through the player's head height, in front of the player
    sweep = [np.array([[x, 1.6, 1.7], [x, 1.6, 0.8]]) for x in np.linspace(-1.0, 1.0, 30)]
    det = CollisionDetector(SK)
    parts = det.player_capsules(TRACKED)
    still_blade = np.array([[3.0, 0.2, 3.0], [3.0, 0.2, 2.5]])  # the player's blade far away, resting
    events = []
    for k, sword in enumerate(sweep + [sweep[-1]] * 5):
        events += det.step(k / 90, k, POSE, sword, still_blade, parts, 1, identity)[0]
    events += det.step(0.5, 45, POSE, sweep[-1], still_blade, parts, None, identity)[0]  # the attack ends
    hits = [e for e in events if e["type"] == "hit"]
    assert len(hits) == 1 and hits[0]["attacker"] == "character" and hits[0]["target"] == "head"
    assert [e["outcome"] for e in events if e["type"] == "strike"] == ["hit"]
    # the same attack against a raised blade: parried, no hit
    det = CollisionDetector(SK)
    parry = np.array([[-0.4, 2.1, 1.3], [-0.4, 1.2, 1.4]])  # raised on the side the attack comes from
    events = []
    for k, sword in enumerate(sweep):
        events += det.step(k / 90, k, POSE, sword, parry, parts, 2, identity)[0]
    events += det.finish(1.0, 90)
    assert not [e for e in events if e["type"] == "hit"]
    assert [e["outcome"] for e in events if e["type"] == "strike"] == ["blocked"]
    assert [e["attacker"] for e in events if e["type"] == "block"] == ["character"]


def test_a_strike_meeting_an_attacking_blade_is_clashed_not_blocked():
    det = CollisionDetector(SK)
    guard = np.array([[0.0, 1.6, 0.45], [0.0, 0.9, 0.45]])
    blades = still(np.array([[-0.5, 1.2, 1.0], [0.5, 1.2, 1.0]]), 5) + list(horizontal_sweep(1.2, 1.0, 0.3, 20)) \
        + still(np.array([[-0.5, 1.2, 0.3], [0.5, 1.2, 0.3]]), 40)
    events, _ = run(det, blades, sword=guard, attack_id=3)
    events += det.finish(1.0, 200)
    outcomes = {(e["attacker"], e["outcome"]) for e in events if e["type"] == "strike"}
    assert outcomes == {("player", "clashed"), ("character", "blocked")}
    assert [e["type"] for e in events if e["type"] in ("block", "clash")] == ["clash"]
