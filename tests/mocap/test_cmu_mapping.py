"""The CMU swordplay clips (Character Creator rig, no sword joint) onto the 24-joint skeleton.

Bone lengths constant within 1 % and a sword that follows the hand holding
it. The files are real third-party data in ``../shared/data/real-strikes/``; skipped when absent.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from collector.mocap.bvh import read_bvh
from collector.mocap.mapping import load_mapping, map_bvh
from touche.skeleton import JOINTS, PARENTS

J = {n: i for i, n in enumerate(JOINTS)}
SWORDPLAY = ("002_07.bvh", "002_08.bvh", "002_09.bvh")


def _mapped(shared_data, name):
    path = shared_data / "real-strikes" / "cmu-swordplay" / name
    return map_bvh(read_bvh(path), load_mapping("character_creator"))


@pytest.mark.parametrize("name", SWORDPLAY + ("002_05.bvh",))
def test_bones_keep_their_length(shared_data, name):
    out = _mapped(shared_data, name)
    pos = out.joint_pos
    assert pos.shape[1:] == (24, 3) and np.isfinite(pos).all()
    assert 1.6 < out.info["skeleton_height_m"] < 2.0
    feet = pos[:, [J["left_foot"], J["right_foot"]], 1]
    assert feet.min() > -0.02 and np.median(feet) < 0.2  # on the floor
    above = pos[:, J["head"], 1] - pos[:, J["hips"], 1]
    assert above.min() > 0.2 and np.median(above) > 0.5  # upright, bending now and then
    # every bone but root -> hips (the root is the floor point between the feet, not a bone)
    for j in range(2, len(JOINTS)):
        length = np.linalg.norm(pos[:, j] - pos[:, PARENTS[j]], axis=1)
        spread = np.abs(length - np.median(length)).max() / np.median(length)
        assert spread <= 0.01, (name, JOINTS[j], spread)


@pytest.mark.parametrize("name", SWORDPLAY)
def test_the_sword_follows_the_right_hand(shared_data, name):
    out = _mapped(shared_data, name)
    pos, rot, sword = out.joint_pos, out.joint_rot, out.sword
    hand = pos[:, J["right_hand"]]
    tip, hilt = sword[:, 0], sword[:, 1]
    np.testing.assert_allclose(np.linalg.norm(tip - hilt, axis=1), 0.95, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(hilt - hand, axis=1), 0.2, atol=1e-6)
    # rigid in the hand: the blade's direction seen from the hand's frame never changes
    blade = (tip - hilt) / 0.95
    local = Rotation.from_quat(rot[:, J["right_hand"]]).inv().apply(blade)
    assert np.abs(local - local[0]).max() < 1e-6
    # and it is the hilt both hands hold: while they are together the left hand sits on the
    # blade's line, above the right one (the mapping's direction was fitted to that line)
    rel = pos[:, J["left_hand"]] - hand
    together = np.linalg.norm(rel, axis=1) < 0.2
    along = np.sum(rel * blade, axis=1)
    off_line = np.linalg.norm(rel - along[:, None] * blade, axis=1)
    assert together.sum() > 100
    assert np.median(off_line[together]) < 0.12 and np.median(along[together]) > 0.03, name
