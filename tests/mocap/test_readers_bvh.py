"""BVH reader and writer: forward kinematics with known answers, channel orders, real files."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from collector.mocap.bvh import BvhError, read_bvh, write_bvh

CHAIN = """HIERARCHY
ROOT Hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Arm
\t{
\t\tOFFSET 10 0 0
\t\tCHANNELS %s
\t\tJOINT Hand
\t\t{
\t\t\tOFFSET 5 0 0
\t\t\tCHANNELS 3 Zrotation Yrotation Xrotation
\t\t\tEnd Site
\t\t\t{
\t\t\t\tOFFSET 2 0 0
\t\t\t}
\t\t}
\t}
}
MOTION
Frames: 2
Frame Time: 0.01
%s
"""


def test_forward_kinematics_known_answer(tmp_path):
    # frame 0: all zero; frame 1: root moved to (1, 2, 3), Arm turned 90 deg about Z
    p = tmp_path / "chain.bvh"
    p.write_text(CHAIN % ("3 Zrotation Xrotation Yrotation", "0 0 0 0 0 0 0 0 0 0 0 0\n1 2 3 0 0 0 90 0 0 0 0 0"))
    clip = read_bvh(p)
    assert clip.joints == ("Hips", "Arm", "Hand") and clip.parents == (-1, 0, 1)
    assert clip.rate == pytest.approx(100.0) and clip.n_frames == 2
    np.testing.assert_allclose(clip.end_sites[2], [2, 0, 0])
    gp, gq = clip.fk()
    np.testing.assert_allclose(gp[0], [[0, 0, 0], [10, 0, 0], [15, 0, 0]], atol=1e-9)
    np.testing.assert_allclose(gp[1], [[1, 2, 3], [11, 2, 3], [11, 7, 3]], atol=1e-9)
    np.testing.assert_allclose(Rotation.from_quat(gq[1, 2]).as_rotvec(), [0, 0, np.pi / 2], atol=1e-9)


def test_channel_order_is_the_order_written(tmp_path):
    angles = np.array([30.0, -50.0, 70.0])
    for order in ("ZXY", "XYZ", "YZX"):
        p = tmp_path / f"{order}.bvh"
        ch = "3 " + " ".join(f"{a}rotation" for a in order)
        p.write_text(CHAIN % (ch, "0 0 0 0 0 0 " + " ".join(map(str, angles)) + " 0 0 0\n" + "0 " * 12))
        clip = read_bvh(p)
        want = Rotation.from_euler(order, angles, degrees=True)  # intrinsic, as written
        assert (Rotation.from_quat(clip.local_rot[0, 1]) * want.inv()).magnitude() < 1e-9


def test_six_channels_on_every_joint_drive_translation(tmp_path):
    p = tmp_path / "six.bvh"
    text = (CHAIN % ("6 Xposition Yposition Zposition Zrotation Xrotation Yrotation", "")).split("MOTION")[0]
    text = text.replace("CHANNELS 3 Zrotation Yrotation Xrotation", "CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation")
    text += "MOTION\nFrames: 1\nFrame Time: 0.0333333\n" + "0 0 0 0 0 0  20 0 0 0 0 0  0 4 0 0 0 0\n"
    p.write_text(text)
    gp, _ = read_bvh(p).fk()
    np.testing.assert_allclose(gp[0], [[0, 0, 0], [20, 0, 0], [20, 4, 0]], atol=1e-9)


def test_write_read_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    T, J = 5, 3
    q = Rotation.random(T * J, random_state=2).as_quat().reshape(T, J, 4)
    offs = np.array([[0, 0, 0], [0, 10, 0], [0, 8, 1]], float)
    root = rng.normal(size=(T, 3))
    write_bvh(tmp_path / "rt.bvh", ["a", "b", "c"], [-1, 0, 1], offs, q, root, 1 / 30)
    clip = read_bvh(tmp_path / "rt.bvh")
    d = Rotation.from_quat(clip.local_rot.reshape(-1, 4)) * Rotation.from_quat(q.reshape(-1, 4)).inv()
    assert d.magnitude().max() < 1e-5
    np.testing.assert_allclose(clip.local_pos[:, 0], root, atol=1e-5)


@pytest.mark.parametrize(
    "name, joints, frames",
    [("dataset-1_slash_normal_001.bvh", 22, 402), ("test_mocapbank.bvh", 19, 455), ("test_freebvh.bvh", 55, 69)],
)
def test_real_files(shared_data, name, joints, frames):
    clip = read_bvh(shared_data / "bvh" / name)
    assert clip.n_joints == joints and clip.n_frames == frames
    gp, gq = clip.fk()
    assert np.isfinite(gp).all() and np.allclose(np.linalg.norm(gq, axis=-1), 1.0)
    assert 100 < clip.rest_height() < 200  # centimetres


def test_malformed_files_are_one_line(tmp_path):
    cases = {
        "nomotion.bvh": "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\n}\n",
        "short.bvh": (CHAIN % ("3 Zrotation Xrotation Yrotation", "0 0 0")),
        "badch.bvh": (CHAIN % ("3 Zrotation Qrotation Yrotation", "0 " * 24)),
        "unclosed.bvh": "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 3 Xrotation Yrotation Zrotation\nMOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0\n",
    }
    for name, text in cases.items():
        p = tmp_path / name
        p.write_text(text)
        with pytest.raises(BvhError) as e:
            read_bvh(p)
        assert "\n" not in str(e.value) and name in str(e.value)
