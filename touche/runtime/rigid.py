"""Keeping the network's character rigid: bone lengths of the skeleton, hands where predicted.

The defence network predicts every joint's position on its own, so its bones stretch (a
trained model's forearms by 10-20 % in fast blocks), and crossfading two poses' positions
shortens bones too. :class:`RigidFit` puts such a pose back on the skeleton, root first:

- the root (the point on the floor between the feet) is put on the floor;
- every joint but the arms' elbows and wrists keeps its predicted direction from its (already
  fitted) parent at the skeleton's bone length; the root -> hips link is the pelvis's height
  over the floor, not a bone, so the hips stay where predicted;
- each arm is solved by two-bone IK from the fitted shoulder to the predicted wrist, the elbow
  in the plane of the predicted elbow; a wrist out of reach moves towards the shoulder, and the
  blade, held in the right hand, moves with it;
- the upper arm's and forearm's rotations are turned by the swing from their predicted bone
  direction to the fitted one (their axes stay consistent with the positions).

The maths is one compiled loop with its numpy twin (:func:`touche.runtime.kernels.rigid_fit`).
"""

from __future__ import annotations

import numpy as np

from touche.runtime.kernels import HAVE_NUMBA, rigid_fit
from touche.runtime.synthesis import CharacterPose
from touche.skeleton import Skeleton

ARMS = (("left_arm", "left_forearm", "left_hand"), ("right_arm", "right_forearm", "right_hand"))
SWORD_HAND = "right_hand"


class RigidFit:
    compiled: bool = HAVE_NUMBA

    def __init__(self, skeleton: Skeleton) -> None:
        self.parents = np.asarray(skeleton.parents, np.int64)
        self.length = np.linalg.norm(np.asarray(skeleton.offsets, np.float64), axis=1)
        arms = [tuple(skeleton.index(n) for n in arm) for arm in ARMS if all(n in skeleton.joints for n in arm)]
        self.arms = np.array(arms, np.int64).reshape(-1, 3)
        solved = set(self.arms[:, 1:].ravel().tolist())
        self.chain = np.array([j for j in range(1, skeleton.n_joints) if j not in solved and self.parents[j] > 0], np.int64)
        self.sword_hand = skeleton.index(SWORD_HAND) if SWORD_HAND in skeleton.joints else -1

    def fit(self, pose: CharacterPose) -> CharacterPose:
        """``pose`` on the skeleton's bone lengths (see the module docstring)."""
        p, axes, sword = rigid_fit(np.ascontiguousarray(pose.joint_pos, np.float64), np.ascontiguousarray(pose.axes, np.float64),
                                   np.ascontiguousarray(pose.sword, np.float64), self.parents, self.length, self.chain,
                                   self.arms, self.sword_hand, compiled=self.compiled)
        return CharacterPose(p, None, sword, axes=axes)
