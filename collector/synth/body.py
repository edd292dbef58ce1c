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


def solve_body(skeleton: Skeleton, track: PoseTrack) -> BodyFrames:
    sk = skeleton
    off = sk.offsets.astype(np.float64)
    idx = {n: i for i, n in enumerate(sk.joints)}
    T = track.n_frames
    J = sk.n_joints
    pos = np.zeros((T, J, 3))
    rots: list[Rotation | None] = [None] * J

    def child_pos(i: int) -> np.ndarray:
        p = sk.parents[i]
        return pos[:, p] + rots[p].apply(rep(off[i], T))

    # --- root: the floor between the ankles, heading given ----------------------------------
    ankles = np.asarray(track.ankles, dtype=np.float64)
    mid = ankles.mean(axis=1)
    pos[:, 0] = np.column_stack([mid[:, 0], np.zeros(T), mid[:, 2]])
    r_root = _yaw(track.heading)
    rots[0] = r_root

    # --- torso from the hilt target -----------------------------------------------------------
    h_local = r_root.inv().apply(track.hilt - pos[:, 0])
    crouch, lean, twist, side = torso_from_hilt(h_local)
    if track.torso_add is not None:
        crouch = crouch + track.torso_add[:, 0]
        lean = lean + track.torso_add[:, 1]
        twist = twist + track.torso_add[:, 2]
        side = side + track.torso_add[:, 3]
    r_hips = r_root * _euler_local(0.35 * lean, 0.35 * twist, 0.3 * side)
    rots[idx["hips"]] = r_hips
    # the root's rotation is the heading of the hips (yaw of their +Z), as the mapping makes it
    fwd = r_hips.apply(rep([0.0, 0.0, 1.0], T))
    rots[0] = _yaw(np.arctan2(fwd[:, 0], fwd[:, 2]))
    # the pelvis moves back as the torso leans forward, and towards the side it bends to
    pelvis = np.column_stack([-0.10 * side, off[idx["hips"], 1] - crouch, -0.12 * np.sin(lean)])
    if track.pelvis_add is not None:
        pelvis = pelvis + track.pelvis_add
    hips = pos[:, 0] + r_root.apply(pelvis)
    # cap the pelvis height so both legs reach their ankles
    l_thigh = float(np.linalg.norm(off[idx["left_leg"]]))
    l_shin = float(np.linalg.norm(off[idx["left_foot"]]))
    reach = LEG_REACH * (l_thigh + l_shin)
    for leg, k in (("left_upleg", 0), ("right_upleg", 1)):
        hip_off = r_hips.apply(rep(off[idx[leg]], T))
        horiz = np.hypot(hips[:, 0] + hip_off[:, 0] - ankles[:, k, 0], hips[:, 2] + hip_off[:, 2] - ankles[:, k, 2])
        y_max = ankles[:, k, 1] + np.sqrt(np.maximum(reach**2 - horiz**2, 0.01)) - hip_off[:, 1]
        hips[:, 1] = np.minimum(hips[:, 1], y_max)
    pos[:, idx["hips"]] = hips

    r_spine_local = _euler_local(0.65 * lean / 3, 0.65 * twist / 3, 0.7 * side / 3)
    parent_rot = r_hips
    for name in ("spine", "spine1", "spine2"):
        i = idx[name]
        pos[:, i] = child_pos(i)
        rots[i] = parent_rot * r_spine_local
        parent_rot = rots[i]
    r_chest = rots[idx["spine2"]]

    # --- neck and head look at the target ----------------------------------------------------
    i_neck, i_head, i_end = idx["neck"], idx["head"], idx["head_end"]
    pos[:, i_neck] = child_pos(i_neck)
    look_local = unit(r_chest.inv().apply(track.look - pos[:, i_neck]))
    yaw = soft_clip(np.arctan2(look_local[:, 0], look_local[:, 2]), -1.0, 1.0)
    pitch = soft_clip(-np.arcsin(np.clip(look_local[:, 1], -1, 1)), -0.6, 0.6)
    r_half = Rotation.from_euler("YX", np.column_stack([yaw / 2, pitch / 2]))
    rots[i_neck] = r_chest * r_half
    pos[:, i_head] = child_pos(i_head)
    rots[i_head] = rots[i_neck] * r_half
    pos[:, i_end] = child_pos(i_end)
    rots[i_end] = rots[i_head]

    # --- the sword frame: blade along +Z, +Y from the hilt back towards the wrist ---------------
    v = unit(track.blade_dir)
    r_shoulder_guess = pos[:, idx["spine2"]] + r_chest.apply(rep(off[idx["right_shoulder"]] + off[idx["right_arm"]], T))
    # the forearm runs roughly from the shoulder to the hilt: the sword's -Y points along it
    wanted = -perpendicular(track.hilt - r_shoulder_guess, v, r_chest.apply(rep([0.0, -1.0, 0.0], T)))
    y_axis = _follow(wanted, v)
    r_sword = Rotation.from_matrix(np.stack([np.cross(y_axis, v), y_axis, v], axis=-1))

    # --- arms: clavicle shrug towards the hand, then two-bone IK --------------------------------
    grip_right = track.hilt
    grip_left = track.hilt - LEFT_GRIP_M * v
    wrist_targets = {
        "right": grip_right + GRIP_M * y_axis,
        "left": grip_left + GRIP_M * y_axis,
    }
    for side_name, sx in (("left", 1.0), ("right", -1.0)):
        i_clav, i_arm = idx[f"{side_name}_shoulder"], idx[f"{side_name}_arm"]
        i_fore, i_hand = idx[f"{side_name}_forearm"], idx[f"{side_name}_hand"]
        pos[:, i_clav] = child_pos(i_clav)
        target = wrist_targets[side_name]
        rest_dir = np.array([sx, 0.0, 0.0])
        want = r_chest.inv().apply(target - pos[:, i_clav])
        rots[i_clav] = r_chest * partial_rotation(rep(rest_dir, T), want, 0.18)
        pos[:, i_arm] = child_pos(i_arm)
        l1 = float(np.linalg.norm(off[i_fore]))
        l2 = float(np.linalg.norm(off[i_hand]))
        pole = r_chest.apply(rep(unit(np.array([0.8 * sx, -1.0, -0.35])), T))
        elbow, wrist = two_bone_ik(pos[:, i_arm], target, l1, l2, pole)
        down = np.array([0.0, -1.0, 0.0])
        rots[i_arm] = rotation_mapping(rest_dir, down, elbow - pos[:, i_arm], pole)
        pos[:, i_fore] = child_pos(i_fore)
        # the forearm's twist follows the hand (the sword's +X), which never flips
        f_dir = unit(wrist - elbow)
        twist_ref = _follow(perpendicular(r_sword.apply(rep([1.0, 0.0, 0.0], T)), f_dir, pole), f_dir)
        rots[i_fore] = rotation_mapping(rest_dir, down, wrist - elbow, twist_ref)
        pos[:, i_hand] = child_pos(i_hand)
        rots[i_hand] = r_sword

    # --- legs: two-bone IK to the ankles, knees over the toes ---------------------------------
    for side_name, k in (("left", 0), ("right", 1)):
        i_up, i_leg = idx[f"{side_name}_upleg"], idx[f"{side_name}_leg"]
        i_foot, i_toe = idx[f"{side_name}_foot"], idx[f"{side_name}_toe"]
        pos[:, i_up] = child_pos(i_up)
        l1 = float(np.linalg.norm(off[i_leg]))
        l2 = float(np.linalg.norm(off[i_foot]))
        r_foot = _yaw(track.foot_yaw[:, k]) * Rotation.from_rotvec(np.outer(track.foot_pitch[:, k], [1.0, 0.0, 0.0]))
        pole = r_foot.apply(rep([0.1 * (1 if k == 0 else -1), 0.0, 1.0], T))
        knee, ankle = two_bone_ik(pos[:, i_up], ankles[:, k], l1, l2, pole, reach=0.9999)
        down, fwd = np.array([0.0, -1.0, 0.0]), np.array([0.0, 0.0, 1.0])
        rots[i_up] = rotation_mapping(down, fwd, knee - pos[:, i_up], pole)
        pos[:, i_leg] = child_pos(i_leg)
        rots[i_leg] = rotation_mapping(down, fwd, ankle - knee, pole)
        pos[:, i_foot] = child_pos(i_foot)
        rots[i_foot] = r_foot
        pos[:, i_toe] = child_pos(i_toe)
        rots[i_toe] = r_foot

    # --- the blade, rigid in the solved right hand -------------------------------------------
    r_hand = rots[idx["right_hand"]]
    hilt = pos[:, idx["right_hand"]] - GRIP_M * r_hand.apply(rep([0.0, 1.0, 0.0], T))
    tip = hilt + BLADE_M * r_hand.apply(rep([0.0, 0.0, 1.0], T))
    quats = continuous_quaternions(np.stack([r.as_quat() for r in rots], axis=1))
    return BodyFrames(
        joint_pos=pos,
        joint_rot=quats,
        sword=np.stack([tip, hilt], axis=1),
        sword_rot=r_sword.as_quat(),
    )
