"""The world <-> character transform and the player's devices in it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from touche.geometry import blade_from_controller, yaw_of
from touche.runtime.placement import CharacterFrame, rotate_vector


def test_a_player_facing_minus_z_has_the_character_straight_ahead_unturned():
    frame = CharacterFrame.facing([0.0, 0.0, 0.0], 1.7, [0.0, 0.0, -1.0])
    assert frame.yaw == pytest.approx(0.0)
    np.testing.assert_allclose(frame.origin, [0.0, 0.0, -1.7])
    # character +Z (its front) points at the player; its left (+X) is the player's right (+X)
    np.testing.assert_allclose(frame.to_world([0.0, 0.0, 1.7]), [0.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(frame.to_world([1.0, 0.0, 0.0]) - frame.origin, [1.0, 0.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("yaw", [0.3, -2.0, math.pi])
def test_a_turned_player_still_faces_the_character(yaw):
    head_q = Rotation.from_rotvec([0.0, yaw, 0.0]).as_quat()
    forward = Rotation.from_quat(head_q).apply([0.0, 0.0, -1.0])
    head = np.array([0.4, 1.6, -0.2])
    frame = CharacterFrame.facing([head[0], 0.0, head[2]], 2.0, forward)
    assert float(yaw_of(np.r_[head, head_q])) == pytest.approx(math.remainder(frame.yaw, 2 * math.pi), abs=1e-9)
    # the player stands 2 m in front of the character along its +Z
    c = frame.to_character(head)
    np.testing.assert_allclose(c, [0.0, 1.6, 2.0], atol=1e-9)
    assert frame.distance_to(head) == pytest.approx(2.0)
    np.testing.assert_allclose(frame.to_world(frame.to_character(head)), head, atol=1e-12)


def test_pose_round_trip():
    frame = CharacterFrame([1.0, 5.0, -2.0], 0.7)
    assert frame.origin[1] == 0.0  # on the floor
    back = CharacterFrame.from_pose(frame.as_pose())
    np.testing.assert_allclose(back.origin, frame.origin)
    assert back.yaw == pytest.approx(0.7)


def test_rotate_vector_equals_scipy_and_the_blade():
    rng = np.random.default_rng(0)
    for q in Rotation.random(50, random_state=1).as_quat():
        v = rng.normal(size=3)
        np.testing.assert_allclose(rotate_vector(q, v), Rotation.from_quat(q).apply(v), atol=1e-12)
    pose = np.r_[[0.2, 1.1, -0.4], Rotation.random(random_state=2).as_quat()]
    tip = pose[:3] + rotate_vector(pose[3:], [0.0, 0.0, -1.0])
    np.testing.assert_allclose(tip, blade_from_controller(pose)[0], atol=1e-12)
