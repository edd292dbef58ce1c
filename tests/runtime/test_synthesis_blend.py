"""Blending the model's pose with animation clips: crossfaded positions, slerped rotations."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from touche import ToucheError
from touche.runtime.synthesis import CharacterPose, blend_poses, fade_weight


def _pose(angle: float, dx: float) -> CharacterPose:
    q = Rotation.from_euler("y", np.full(3, angle)[:, None]).as_quat()
    p = np.array([[0.0, 0, 0], [0, 1, 0], [0, 1.5, 0]]) + [dx, 0, 0]
    return CharacterPose(p, q, np.array([[dx, 1.5, 1.0], [dx, 1.0, 0.3]]))


def test_ends_and_midpoint():
    a, b = _pose(0.0, 0.0), _pose(1.2, 0.4)
    for w, want in ((0.0, a), (1.0, b)):
        c = blend_poses(a, b, w)
        np.testing.assert_allclose(c.joint_pos, want.joint_pos, atol=1e-12)
        np.testing.assert_allclose(np.abs(np.sum(c.joint_rot * want.joint_rot, -1)), 1.0, atol=1e-12)
    c = blend_poses(a, b, 0.25)
    np.testing.assert_allclose(c.joint_pos[:, 0], 0.1)
    np.testing.assert_allclose(c.sword[:, 0], 0.1)
    # slerp: a quarter of the way along the arc, unit length
    np.testing.assert_allclose(Rotation.from_quat(c.joint_rot).magnitude(), 0.3, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(c.joint_rot, axis=-1), 1.0)


def test_shortest_arc_and_axes_poses():
    a = _pose(0.0, 0.0)
    b = CharacterPose(a.joint_pos, None, a.sword, axes=_pose(-0.5, 0).axes)  # rotations given as axes
    c = blend_poses(a, b, 0.5)
    np.testing.assert_allclose(Rotation.from_quat(c.joint_rot).as_rotvec()[:, 1], -0.25, atol=1e-9)


def test_mismatch_is_an_error():
    a = _pose(0.0, 0.0)
    b = CharacterPose(a.joint_pos[:2], a.joint_rot[:2], a.sword)
    with pytest.raises(ToucheError, match="3 and 2 joints"):
        blend_poses(a, b, 0.5)


def test_fade_weight_is_a_smooth_ramp():
    assert fade_weight(-1.0, 0.3) == 0.0 and fade_weight(0.3, 0.3) == 1.0 and fade_weight(0.15, 0.3) == pytest.approx(0.5)
    assert fade_weight(0.1, 0.0) == 1.0
    w = [fade_weight(t, 1.0) for t in np.linspace(0, 1, 101)]
    assert all(np.diff(w) >= 0)
