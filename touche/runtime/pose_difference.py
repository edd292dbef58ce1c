"""The paper's pose difference D (Equation 1), in square metres.

Each bone is a pair of 3-D points (A, B). For two poses, bone i contributes the areas of the
four triangles from the bone ends to their midpoint ``M = (A¹ + B¹ + A² + B²) / 4``::

    D = Σ_i ▵(A¹, B¹, M) + ▵(A², B², M) + ▵(A¹, A², M) + ▵(B¹, B², M)

which estimates the area of the skew quadrilateral A¹B¹B²A² swept between the two bones.
The bones are the skeleton's (parent, child) pairs plus the blade (hilt, tip) as one more.
"""

from __future__ import annotations

import numpy as np

from touche.skeleton import Skeleton


def triangle_area(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """(...) areas of triangles with corners (..., 3)."""
    return 0.5 * np.linalg.norm(np.cross(y - x, z - x), axis=-1)


def bone_differences(a1: np.ndarray, b1: np.ndarray, a2: np.ndarray, b2: np.ndarray) -> np.ndarray:
    """(..., N) per-bone terms of D for bone ends (..., N, 3) of pose 1 (a1, b1) and pose 2."""
    a1, b1, a2, b2 = (np.asarray(v, dtype=np.float64) for v in (a1, b1, a2, b2))
    m = 0.25 * (a1 + b1 + a2 + b2)
    return (
        triangle_area(a1, b1, m)
        + triangle_area(a2, b2, m)
        + triangle_area(a1, a2, m)
        + triangle_area(b1, b2, m)
    )


def bone_names(skeleton: Skeleton) -> list[str]:
    """Names of the bones of :func:`pose_bones`: each bone by its child joint, then ``sword``."""
    return [skeleton.joints[c] for _, c in skeleton.bones()] + ["sword"]


def pose_bones(skeleton: Skeleton, joint_pos: np.ndarray, sword: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bone ends (A, B), each (..., N, 3): parent and child joints, then the blade's hilt and tip."""
    joint_pos, sword = np.asarray(joint_pos, dtype=np.float64), np.asarray(sword, dtype=np.float64)
    bones = np.asarray(skeleton.bones())
    a = np.concatenate([joint_pos[..., bones[:, 0], :], sword[..., 1:2, :]], axis=-2)
    b = np.concatenate([joint_pos[..., bones[:, 1], :], sword[..., 0:1, :]], axis=-2)
    return a, b


def pose_difference(
    skeleton: Skeleton, pos1: np.ndarray, sword1: np.ndarray, pos2: np.ndarray, sword2: np.ndarray, *, per_bone: bool = False
) -> np.ndarray:
    """D (...) between poses given as joint positions (..., J, 3) and blades (..., 2, 3) [tip, hilt].

    With ``per_bone`` the (..., N) terms are returned instead of their sum.
    """
    a1, b1 = pose_bones(skeleton, pos1, sword1)
    a2, b2 = pose_bones(skeleton, pos2, sword2)
    d = bone_differences(a1, b1, a2, b2)
    return d if per_bone else d.sum(axis=-1)
