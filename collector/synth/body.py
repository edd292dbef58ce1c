"""The procedural body: from a few driving tracks to the 24 joints and the character's blade.

A :class:`PoseTrack` holds what a clip generator decides per frame (the ankles on the floor,
where the right hand's hilt should be and where the blade points, where the head looks, the
root's heading and additive torso offsets). :func:`solve_body` turns it into global joint
positions and rotations of the 24-joint skeleton, vectorised over frames:

- the torso (crouch, lean, twist, side bend) follows the hilt target by smooth rules, so a
  low block crouches and leans, a wide one twists;
- pelvis height is capped so both legs reach their ankles; legs and arms are analytic two-bone
  IK with knees over the toes and elbows down and out;
- the blade is rigid in the right hand (whose global rotation is the sword's frame): the hilt
  sits ``GRIP_M`` from the wrist along the sword's -Y and the blade runs along its +Z, so ``sword`` follows the solved hand exactly
  (a target out of reach moves the blade, never stretches a bone).

The root is on the floor below the midpoint of the ankles, turned to the heading of the hips
(yaw of their +Z), which is how ``collector.mocap.mapping`` places it from markers.

Consistency: for every joint except ``hips`` (whose offset from the floor-level ``root`` is
the pelvis translation, as a BVH root's position channels), ``pos[i] = pos[parent] +
R[parent] @ offset[i]`` with ``R`` the global rotations returned, which are identity at rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from collector.synth.kinematics import (
    partial_rotation,
    perpendicular,
    rep,
    rotation_mapping,
    soft_clip,
    two_bone_ik,
    unit,
)
from touche.geometry import continuous_quaternions
from touche.skeleton import Skeleton

BLADE_M = 1.0  # the character's blade, hilt (guard) to tip
GRIP_M = 0.08  # wrist to the hilt, along the sword's +Y
LEFT_GRIP_M = 0.15  # the left hand sits this far below the hilt on the handle
LEG_REACH = 0.985  # fraction of full leg extension the pelvis height allows


@dataclass
class PoseTrack:
    """Driving tracks of one clip (T frames), in character space."""

    ankles: np.ndarray  # (T, 2, 3) left, right ankle positions
    foot_yaw: np.ndarray  # (T, 2) heading of each foot about +Y (0 = toes along +Z)
    foot_pitch: np.ndarray  # (T, 2) toe-down pitch of each foot (walking), radians
    hilt: np.ndarray  # (T, 3) where the hilt of the character's blade should be
    blade_dir: np.ndarray  # (T, 3) unit direction hilt -> tip wanted
    look: np.ndarray  # (T, 3) a point the head looks at
    heading: np.ndarray  # (T,) root yaw about +Y
    torso_add: np.ndarray | None = None  # (T, 4) additive crouch (m), lean, twist, side (rad)
    pelvis_add: np.ndarray | None = None  # (T, 3) additive pelvis offset in the root frame (m)

    @property
    def n_frames(self) -> int:
        return int(self.hilt.shape[0])


@dataclass
class BodyFrames:
    joint_pos: np.ndarray  # (T, J, 3)
    joint_rot: np.ndarray  # (T, J, 4) global, x y z w
    sword: np.ndarray  # (T, 2, 3) [tip, hilt]
    sword_rot: np.ndarray  # (T, 4) the sword's frame (blade along +Z, wrist side -Y)


def _yaw(angle: np.ndarray) -> Rotation:
    return Rotation.from_rotvec(np.outer(np.asarray(angle, dtype=np.float64), [0.0, 1.0, 0.0]))


def _euler_local(lean: np.ndarray, twist: np.ndarray, side: np.ndarray) -> Rotation:
    """Local torso rotation: twist about +Y, then lean forward (towards +Z), then side bend."""
    # forward lean tips +Y towards +Z: a positive rotation about +X
    return Rotation.from_euler("YXZ", np.column_stack([twist, lean, -side]))


def _follow(wanted: np.ndarray, v: np.ndarray, rate: float = 0.2) -> np.ndarray:
    """(T, 3) unit vectors perpendicular to ``v`` that turn towards ``wanted`` without jumps.

    ``wanted`` flips where the blade points along the forearm; following it at ``rate`` per
    frame (transported perpendicular to the blade) keeps the sword's roll continuous.
    """
    out = np.empty_like(wanted)
    y = wanted[0]
    for t in range(wanted.shape[0]):
        y = (1 - rate) * y + rate * wanted[t]
        y = y - (y @ v[t]) * v[t]
        n = np.linalg.norm(y)
        y = y / n if n > 1e-6 else wanted[t]
        out[t] = y
    return out


def torso_from_hilt(h: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Smooth rules: (crouch m, lean rad, twist rad, side rad) for hilt targets in the root frame."""
    hx, hy, hz = h[:, 0], h[:, 1], h[:, 2]
    crouch = soft_clip(0.05 + 0.55 * np.maximum(0.0, 1.15 - hy) + 0.15 * np.maximum(0.0, hz - 0.45), 0.0, 0.36)
    lean = soft_clip(0.05 + 0.9 * (hz - 0.35) + 0.6 * np.maximum(0.0, 1.0 - hy) + 0.3 * np.maximum(0.0, hx), -0.25, 0.7)
    twist = soft_clip(1.4 * (hx + 0.08), -0.8, 0.8)
    side = soft_clip(0.5 * (hx + 0.05) - 0.1 * np.maximum(0.0, hy - 1.6), -0.35, 0.35)
    return crouch, lean, twist, side


class _Pose:
    """The pose being solved: (T, J, 3) positions and global rotations, filled parents first."""

    def __init__(self, skeleton: Skeleton, track: PoseTrack) -> None:
        self.sk, self.track = skeleton, track
        self.off = skeleton.offsets.astype(np.float64)
        self.idx = {n: i for i, n in enumerate(skeleton.joints)}
        self.T = track.n_frames
        self.pos = np.zeros((self.T, skeleton.n_joints, 3))
        self.rots: list[Rotation | None] = [None] * skeleton.n_joints
        self.ankles = np.asarray(track.ankles, dtype=np.float64)

    def child_pos(self, i: int) -> np.ndarray:
        p = self.sk.parents[i]
        return self.pos[:, p] + self.rots[p].apply(rep(self.off[i], self.T))

    def place(self, i: int) -> None:
        """Joint ``i`` at its offset from its (solved) parent."""
        self.pos[:, i] = self.child_pos(i)

    def bone(self, i: int) -> float:
        """Length of the bone from joint ``i``'s parent to it."""
        return float(np.linalg.norm(self.off[i]))

    def along(self, r: Rotation, v) -> np.ndarray:
        """(T, 3) the constant vector ``v`` turned by the (T,) rotations ``r``."""
        return r.apply(rep(v, self.T))


def _solve_root(b: _Pose) -> Rotation:
    """The root on the floor between the ankles, turned to the track's heading."""
    mid = b.ankles.mean(axis=1)
    b.pos[:, 0] = np.column_stack([mid[:, 0], np.zeros(b.T), mid[:, 2]])
    b.rots[0] = _yaw(b.track.heading)
    return b.rots[0]


def _torso_angles(b: _Pose, r_root: Rotation) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(crouch, lean, twist, side) from the hilt target, plus the track's additive offsets."""
    h_local = r_root.inv().apply(b.track.hilt - b.pos[:, 0])
    crouch, lean, twist, side = torso_from_hilt(h_local)
    if b.track.torso_add is not None:
        add = b.track.torso_add
        crouch, lean, twist, side = crouch + add[:, 0], lean + add[:, 1], twist + add[:, 2], side + add[:, 3]
    return crouch, lean, twist, side


def _cap_pelvis(b: _Pose, hips: np.ndarray, r_hips: Rotation) -> None:
    """Lowers ``hips`` (in place) where a leg could not reach its ankle."""
    reach = LEG_REACH * (b.bone(b.idx["left_leg"]) + b.bone(b.idx["left_foot"]))
    ankles = b.ankles
    for leg, k in (("left_upleg", 0), ("right_upleg", 1)):
        hip_off = b.along(r_hips, b.off[b.idx[leg]])
        horiz = np.hypot(hips[:, 0] + hip_off[:, 0] - ankles[:, k, 0], hips[:, 2] + hip_off[:, 2] - ankles[:, k, 2])
        y_max = ankles[:, k, 1] + np.sqrt(np.maximum(reach**2 - horiz**2, 0.01)) - hip_off[:, 1]
        hips[:, 1] = np.minimum(hips[:, 1], y_max)


def _solve_hips(b: _Pose, r_root: Rotation, crouch, lean, twist, side) -> Rotation:
    i_hips = b.idx["hips"]
    r_hips = r_root * _euler_local(0.35 * lean, 0.35 * twist, 0.3 * side)
    b.rots[i_hips] = r_hips
    # the root's rotation is the heading of the hips (yaw of their +Z), as the mapping makes it
    fwd = b.along(r_hips, [0.0, 0.0, 1.0])
    b.rots[0] = _yaw(np.arctan2(fwd[:, 0], fwd[:, 2]))
    # the pelvis moves back as the torso leans forward, and towards the side it bends to
    pelvis = np.column_stack([-0.10 * side, b.off[i_hips, 1] - crouch, -0.12 * np.sin(lean)])
    if b.track.pelvis_add is not None:
        pelvis = pelvis + b.track.pelvis_add
    hips = b.pos[:, 0] + r_root.apply(pelvis)
    _cap_pelvis(b, hips, r_hips)
    b.pos[:, i_hips] = hips
    return r_hips


def _solve_spine(b: _Pose, r_hips: Rotation, lean, twist, side) -> Rotation:
    """The three spine joints share the torso's remaining bend; returns the chest's rotation."""
    r_spine_local = _euler_local(0.65 * lean / 3, 0.65 * twist / 3, 0.7 * side / 3)
    parent_rot = r_hips
    for name in ("spine", "spine1", "spine2"):
        i = b.idx[name]
        b.place(i)
        b.rots[i] = parent_rot * r_spine_local
        parent_rot = b.rots[i]
    return parent_rot


def _solve_head(b: _Pose, r_chest: Rotation) -> None:
    """Neck and head share the turn towards the look target, half each."""
    i_neck, i_head, i_end = b.idx["neck"], b.idx["head"], b.idx["head_end"]
    b.place(i_neck)
    look_local = unit(r_chest.inv().apply(b.track.look - b.pos[:, i_neck]))
    yaw = soft_clip(np.arctan2(look_local[:, 0], look_local[:, 2]), -1.0, 1.0)
    pitch = soft_clip(-np.arcsin(np.clip(look_local[:, 1], -1, 1)), -0.6, 0.6)
    r_half = Rotation.from_euler("YX", np.column_stack([yaw / 2, pitch / 2]))
    b.rots[i_neck] = r_chest * r_half
    b.place(i_head)
    b.rots[i_head] = b.rots[i_neck] * r_half
    b.place(i_end)
    b.rots[i_end] = b.rots[i_head]


def _sword_frame(b: _Pose, r_chest: Rotation) -> tuple[np.ndarray, np.ndarray, Rotation]:
    """(blade direction, sword +Y, sword rotation): blade along +Z, +Y from the hilt back to the wrist."""
    v = unit(b.track.blade_dir)
    r_shoulder_guess = b.pos[:, b.idx["spine2"]] + b.along(
        r_chest, b.off[b.idx["right_shoulder"]] + b.off[b.idx["right_arm"]])
    # the forearm runs roughly from the shoulder to the hilt: the sword's -Y points along it
    wanted = -perpendicular(b.track.hilt - r_shoulder_guess, v, b.along(r_chest, [0.0, -1.0, 0.0]))
    y_axis = _follow(wanted, v)
    return v, y_axis, Rotation.from_matrix(np.stack([np.cross(y_axis, v), y_axis, v], axis=-1))


def _solve_arm(b: _Pose, side_name: str, sx: float, target: np.ndarray, r_chest: Rotation,
               r_sword: Rotation) -> None:
    """Clavicle shrug towards the wrist target, then two-bone IK, elbow down and out."""
    i_clav, i_arm = b.idx[f"{side_name}_shoulder"], b.idx[f"{side_name}_arm"]
    i_fore, i_hand = b.idx[f"{side_name}_forearm"], b.idx[f"{side_name}_hand"]
    b.place(i_clav)
    rest_dir = np.array([sx, 0.0, 0.0])
    want = r_chest.inv().apply(target - b.pos[:, i_clav])
    b.rots[i_clav] = r_chest * partial_rotation(rep(rest_dir, b.T), want, 0.18)
    b.place(i_arm)
    pole = b.along(r_chest, unit(np.array([0.8 * sx, -1.0, -0.35])))
    elbow, wrist = two_bone_ik(b.pos[:, i_arm], target, b.bone(i_fore), b.bone(i_hand), pole)
    down = np.array([0.0, -1.0, 0.0])
    b.rots[i_arm] = rotation_mapping(rest_dir, down, elbow - b.pos[:, i_arm], pole)
    b.place(i_fore)
    # the forearm's twist follows the hand (the sword's +X), which never flips
    f_dir = unit(wrist - elbow)
    twist_ref = _follow(perpendicular(b.along(r_sword, [1.0, 0.0, 0.0]), f_dir, pole), f_dir)
    b.rots[i_fore] = rotation_mapping(rest_dir, down, wrist - elbow, twist_ref)
    b.place(i_hand)
    b.rots[i_hand] = r_sword


def _solve_leg(b: _Pose, side_name: str, k: int) -> None:
    """Two-bone IK to ankle ``k``, knee over the toes."""
    i_up, i_leg = b.idx[f"{side_name}_upleg"], b.idx[f"{side_name}_leg"]
    i_foot, i_toe = b.idx[f"{side_name}_foot"], b.idx[f"{side_name}_toe"]
    b.place(i_up)
    r_foot = _yaw(b.track.foot_yaw[:, k]) * Rotation.from_rotvec(np.outer(b.track.foot_pitch[:, k], [1.0, 0.0, 0.0]))
    pole = b.along(r_foot, [0.1 * (1 if k == 0 else -1), 0.0, 1.0])
    knee, ankle = two_bone_ik(b.pos[:, i_up], b.ankles[:, k], b.bone(i_leg), b.bone(i_foot), pole, reach=0.9999)
    down, fwd = np.array([0.0, -1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    b.rots[i_up] = rotation_mapping(down, fwd, knee - b.pos[:, i_up], pole)
    b.place(i_leg)
    b.rots[i_leg] = rotation_mapping(down, fwd, ankle - knee, pole)
    b.place(i_foot)
    b.rots[i_foot] = r_foot
    b.place(i_toe)
    b.rots[i_toe] = r_foot


def solve_body(skeleton: Skeleton, track: PoseTrack) -> BodyFrames:
    b = _Pose(skeleton, track)
    r_root = _solve_root(b)
    crouch, lean, twist, side = _torso_angles(b, r_root)
    r_hips = _solve_hips(b, r_root, crouch, lean, twist, side)
    r_chest = _solve_spine(b, r_hips, lean, twist, side)
    _solve_head(b, r_chest)
    v, y_axis, r_sword = _sword_frame(b, r_chest)
    wrist_targets = {
        "right": track.hilt + GRIP_M * y_axis,
        "left": track.hilt - LEFT_GRIP_M * v + GRIP_M * y_axis,
    }
    for side_name, sx in (("left", 1.0), ("right", -1.0)):
        _solve_arm(b, side_name, sx, wrist_targets[side_name], r_chest, r_sword)
    for side_name, k in (("left", 0), ("right", 1)):
        _solve_leg(b, side_name, k)
    # the blade, rigid in the solved right hand
    r_hand = b.rots[b.idx["right_hand"]]
    hilt = b.pos[:, b.idx["right_hand"]] - GRIP_M * b.along(r_hand, [0.0, 1.0, 0.0])
    tip = hilt + BLADE_M * b.along(r_hand, [0.0, 0.0, 1.0])
    quats = continuous_quaternions(np.stack([r.as_quat() for r in b.rots], axis=1))
    return BodyFrames(
        joint_pos=b.pos,
        joint_rot=quats,
        sword=np.stack([tip, hilt], axis=1),
        sword_rot=r_sword.as_quat(),
    )
