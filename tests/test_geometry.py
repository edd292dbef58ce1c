import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from touche import geometry as g


@pytest.fixture
def poses():
    rng = np.random.default_rng(0)
    return g.make_pose(rng.normal(size=(50, 3)), Rotation.random(50, random_state=1).as_quat())


def test_pose_matrix_roundtrip(poses):
    back = g.matrix_to_pose(g.pose_to_matrix(poses))
    np.testing.assert_allclose(back[:, :3], poses[:, :3], atol=1e-12)
    dots = np.abs(np.sum(back[:, 3:] * poses[:, 3:], axis=1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-12)


def test_relative_then_compose_is_identity(poses):
    rel = g.relative_pose(poses[:-1], poses[1:])
    back = g.compose_poses(poses[:-1], rel)
    np.testing.assert_allclose(back[:, :3], poses[1:, :3], atol=1e-12)


def test_blade_runs_along_minus_z():
    pose = g.make_pose([0.1, 1.2, -0.3], Rotation.from_euler("x", [[90]], degrees=True).as_quat()[0])
    tip, hilt = g.blade_from_controller(pose, 0.8)
    np.testing.assert_allclose(hilt, [0.1, 1.2, -0.3])
    # -Z rotated +90° about X points up (+Y)
    np.testing.assert_allclose(tip, [0.1, 2.0, -0.3], atol=1e-12)
    np.testing.assert_allclose(g.blade_direction(np.stack([tip, hilt])), [0, 1, 0], atol=1e-12)


def test_yaw_convention():
    q = Rotation.from_euler("y", [[30]], degrees=True).as_quat()[0]
    assert g.yaw_of(q) == pytest.approx(np.radians(30))
    assert g.yaw_of(np.array([0, 0, 0, 1.0])) == pytest.approx(0.0)


def test_head_frame_streaming_equals_batch(poses):
    poses = poses.copy()
    poses[:, 3:] = Rotation.from_euler("y", np.linspace(0, 8 * np.pi, 50)[:, None]).as_quat()  # wraps several times
    alpha = g.smoothing_alpha(0.5, 90.0)
    batch = g.head_reference_frames(poses, alpha)
    sm = g.HeadFrameSmoother(alpha)
    stream = np.array([sm.update(p) for p in poses])
    np.testing.assert_allclose(stream, batch, atol=1e-9)
    # the frame keeps only yaw: its Y axis stays vertical
    up = Rotation.from_quat(batch[:, 3:]).apply([0, 1, 0])
    np.testing.assert_allclose(up, np.tile([0, 1, 0], (50, 1)), atol=1e-12)


def test_head_frame_smooths_position():
    head = np.zeros((200, 7))
    head[:, 6] = 1
    head[100:, 0] = 1.0  # a step
    f = g.head_reference_frames(head, 0.1)
    assert f[100, 0] == pytest.approx(0.1)
    assert 0.99 < f[-1, 0] <= 1.0


def test_closest_points_between_segments():
    rng = np.random.default_rng(2)
    p1, q1, p2, q2 = (rng.normal(size=(200, 3)) for _ in range(4))
    c1, c2, d = g.closest_points_segments(p1, q1, p2, q2)
    # brute force over a fine parameter grid
    s = np.linspace(0, 1, 201)
    a = p1[:, None] + (q1 - p1)[:, None] * s[None, :, None]
    b = p2[:, None] + (q2 - p2)[:, None] * s[None, :, None]
    brute = np.linalg.norm(a[:, :, None] - b[:, None, :], axis=-1).min(axis=(1, 2))
    assert np.all(d <= brute + 1e-9)
    assert np.all(d >= brute - 0.02)
    np.testing.assert_allclose(np.linalg.norm(c1 - c2, axis=-1), d)
    # crossing segments meet
    c1, c2, d = g.closest_points_segments([0, 0, 0], [1, 0, 0], [0.5, -1, 0], [0.5, 1, 0])
    assert d == pytest.approx(0) and np.allclose(c1, [0.5, 0, 0])
    # a degenerate (point) segment
    _, _, d = g.closest_points_segments([0, 1, 0], [0, 1, 0], [-1, 0, 0], [1, 0, 0])
    assert d == pytest.approx(1)


def test_yaw_pitch_towards():
    yp = g.yaw_pitch_towards(np.zeros(3), np.array([1.0, 1.0, 1.0]))
    assert yp[0] == pytest.approx(np.pi / 4)
    assert yp[1] == pytest.approx(np.arctan2(1, np.sqrt(2)))
    # in a frame turned 90° about +Y, a target straight ahead in the world lies at -90°
    frame = g.make_pose([0, 0, 0], Rotation.from_euler("y", [[90]], degrees=True).as_quat()[0])
    yp = g.yaw_pitch_towards(np.zeros(3), np.array([0, 0, 1.0]), frame)
    assert yp[0] == pytest.approx(-np.pi / 2)


def test_continuous_quaternions():
    q = Rotation.from_euler("z", np.linspace(0, 3 * np.pi, 100)[:, None]).as_quat()
    q[::3] *= -1
    c = g.continuous_quaternions(q)
    assert np.all(np.sum(c[1:] * c[:-1], axis=1) > 0)
