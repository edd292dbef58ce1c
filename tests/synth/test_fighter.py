"""The procedural fighter's clips satisfy their own invariants."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from collector.synth.body import GRIP_M
from collector.synth.fighter import generate_clips
from collector.synth.motion import class_direction
from touche.data.schema import CLIP_KINDS
from touche.geometry import closest_points_segments


@pytest.fixture(scope="module")
def clips():
    return generate_clips(1.0, 3)


def test_all_kinds_and_directions(clips):
    _, cl = clips
    assert {c.kind for c in cl} == set(CLIP_KINDS)
    assert {c.direction for c in cl if c.kind == "attack"} == set(range(1, 9))
    assert all(c.direction == 0 for c in cl if c.kind != "attack")
    assert sum(c.duration for c in cl) >= 60.0
    assert all(c.fps == 30.0 and not c.problems() for c in cl)
    strikes = [s["direction"] for c in cl if c.kind == "defence" for s in c.attrs["strikes"]]
    assert set(strikes) == set(range(1, 9))


def test_deterministic_in_seed():
    _, a = generate_clips(0.3, 7)
    _, b = generate_clips(0.3, 7)
    _, c = generate_clips(0.3, 8)
    assert [x.name for x in a] == [x.name for x in b]
    assert np.array_equal(a[0].joint_pos, b[0].joint_pos)
    assert not np.array_equal(a[0].joint_pos[:50], c[0].joint_pos[:50])


def test_bones_rigid_and_rotations_consistent(clips):
    sk, cl = clips
    hips = sk.index("hips")
    for c in cl:
        for i, p in enumerate(sk.parents):
            if p < 0 or i == hips:
                continue  # root -> hips carries the pelvis translation
            bone = np.linalg.norm(c.joint_pos[:, i] - c.joint_pos[:, p], axis=-1)
            assert np.allclose(bone, np.linalg.norm(sk.offsets[i]), atol=1e-4), (c.name, sk.joints[i])
            pred = c.joint_pos[:, p] + Rotation.from_quat(c.joint_rot[:, p]).apply(sk.offsets[i])
            assert np.abs(pred - c.joint_pos[:, i]).max() < 1e-4, (c.name, sk.joints[i])
        norms = np.linalg.norm(c.joint_rot, axis=-1)
        assert np.abs(norms - 1).max() < 1e-5


def test_feet_on_the_floor_and_root_between_them(clips):
    sk, cl = clips
    toes = [sk.index("left_toe"), sk.index("right_toe")]
    for c in cl:
        toe_y = c.joint_pos[:, toes, 1]
        assert toe_y.min() > -1e-4, c.name  # never through the floor
        assert toe_y.min(axis=1).max() < 0.0101, c.name  # one foot always down
        assert np.abs(c.joint_pos[:, 0, 1]).max() < 1e-6
        if c.kind != "walk":
            assert np.abs(toe_y - 0.01).max() < 2e-3, c.name  # both planted
        feet = c.joint_pos[:, [sk.index("left_foot"), sk.index("right_foot")]]
        mid = feet.mean(axis=1)
        assert np.abs(mid[:, [0, 2]] - c.joint_pos[:, 0, [0, 2]]).max() < 1e-5
        # character space of the first frame: root at the origin, facing +Z
        assert np.abs(c.joint_pos[0, 0]).max() < 1e-6
        assert np.abs(Rotation.from_quat(c.joint_rot[0, 0]).magnitude()) < 1e-5


def test_walk_goes_towards_the_opponent(clips):
    _, cl = clips
    for c in (c for c in cl if c.kind == "walk"):
        dz = c.joint_pos[-1, 0, 2] - c.joint_pos[0, 0, 2]
        assert dz == pytest.approx(c.attrs["distance_m"], abs=0.01)
        speed = np.linalg.norm(np.diff(c.joint_pos[:, 0], axis=0), axis=-1) * c.fps
        assert speed.max() < 3.0


def test_blade_rigid_in_the_right_hand(clips):
    sk, cl = clips
    hand = sk.index("right_hand")
    for c in cl:
        r = Rotation.from_quat(c.joint_rot[:, hand])
        hilt = c.joint_pos[:, hand] - GRIP_M * r.apply([0.0, 1.0, 0.0])
        assert np.abs(hilt - c.sword[:, 1]).max() < 1e-4
        assert np.allclose(np.linalg.norm(c.sword[:, 0] - c.sword[:, 1], axis=-1), 1.0, atol=1e-4)
        assert np.allclose(np.linalg.norm(c.opponent_sword[:, 0] - c.opponent_sword[:, 1], axis=-1), 1.0, atol=1e-4)


def test_blocks_meet_the_incoming_blade(clips):
    _, cl = clips
    n = 0
    for c in (c for c in cl if c.kind == "defence"):
        tc = np.array(c.attrs["contacts"])
        _, _, d = closest_points_segments(
            c.sword[tc, 0], c.sword[tc, 1], c.opponent_sword[tc, 0], c.opponent_sword[tc, 1]
        )
        assert d.max() < 0.03, c.name
        # away from strikes (during the guard) the blades are apart
        _, _, d_all = closest_points_segments(
            c.sword[:, 0], c.sword[:, 1], c.opponent_sword[:, 0], c.opponent_sword[:, 1]
        )
        assert d_all[: c.attrs["strikes"][0]["windup"]].min() > 0.03
        for s in c.attrs["strikes"]:
            # the incoming blade travels along its class direction just before contact
            k, t = s["direction"], s["contact"]
            move = c.opponent_sword[t, 0] - c.opponent_sword[t - 3, 0]
            assert move[:2] @ class_direction(k)[:2] > 0.02
        n += len(tc)
    assert n >= 8


def test_fifteen_minutes_quickly():
    _, cl = generate_clips(15, 0)
    assert sum(c.duration for c in cl) >= 15 * 60
    assert {c.kind for c in cl} == set(CLIP_KINDS)


def test_no_flips_in_rotations(clips):
    """Global rotations turn smoothly: no joint spins faster than 20 rad/s (no twist flips)."""
    sk, cl = clips
    for c in cl:
        for j in range(sk.n_joints):
            r = Rotation.from_quat(c.joint_rot[:, j])
            w = (r[1:] * r[:-1].inv()).magnitude() * c.fps
            assert w.max() < 20.0, (c.name, sk.joints[j], float(w.max()))
        dots = np.sum(c.joint_rot[1:] * c.joint_rot[:-1], axis=-1)
        assert dots.min() > 0  # continuous signs, ready for slerp


def test_root_turns_with_the_hips(clips):
    sk, cl = clips
    hips = sk.index("hips")
    for c in cl[:5]:
        fwd = Rotation.from_quat(c.joint_rot[:, hips]).apply([0.0, 0.0, 1.0])
        yaw = np.arctan2(fwd[:, 0], fwd[:, 2])
        root_fwd = Rotation.from_quat(c.joint_rot[:, 0]).apply([0.0, 0.0, 1.0])
        assert np.allclose(root_fwd[:, 1], 0.0, atol=1e-6)
        assert np.allclose(np.arctan2(root_fwd[:, 0], root_fwd[:, 2]), yaw, atol=1e-5)
