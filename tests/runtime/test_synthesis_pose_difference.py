"""The paper's pose difference (Equation 1) with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from touche.runtime.pose_difference import bone_differences, bone_names, pose_difference
from touche.skeleton import default_skeleton


def test_rectangle_area_for_a_translated_bone():
    # a bone of length L moved by d perpendicular to itself sweeps an L × d rectangle
    a1, b1 = np.array([0.0, 0, 0]), np.array([0.0, 0.5, 0])
    a2, b2 = a1 + [0.2, 0, 0], b1 + [0.2, 0, 0]
    assert bone_differences(a1, b1, a2, b2) == pytest.approx(0.5 * 0.2)
    assert bone_differences(a1, b1, a1, b1) == 0.0


def test_skeleton_pose_difference():
    sk = default_skeleton()
    p = sk.rest_positions()
    sword = np.array([[0.0, 1.6, 1.0], [0.0, 1.0, 0.3]])
    assert pose_difference(sk, p, sword, p, sword) == pytest.approx(0.0, abs=1e-12)
    moved = sword + [0.1, 0.0, 0.0]
    per = pose_difference(sk, p, sword, p, moved, per_bone=True)
    names = bone_names(sk)
    assert len(names) == per.shape[-1] == sk.n_joints  # 23 bones + the blade
    assert names[-1] == "sword" and per[:-1].sum() == pytest.approx(0.0, abs=1e-12)
    # the blade (length |tip - hilt|) moved 0.1 m along X, perpendicular to it
    assert per[-1] == pytest.approx(np.linalg.norm(sword[0] - sword[1]) * 0.1)
    # vectorised over frames
    d = pose_difference(sk, np.stack([p, p]), np.stack([sword, sword]), np.stack([p, p]), np.stack([sword, moved]))
    assert d[0] == pytest.approx(0.0, abs=1e-12) and d[1] == pytest.approx(per.sum())
