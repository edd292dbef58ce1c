"""The synthetic studio's marker set: 64 body markers on 16 segments and 4 on each sword.

Every marked segment carries four markers rigid in its joint's frame (the frame of the global
joint rotation, identity at rest): a pair symmetric about the joint (so their centroid *is*
the joint), a third in a plane with the pair (so two axes of the joint's frame follow exactly
from the three), and a fourth in general position (so a swap of the pair shows in the rigid
distances, and rigid-body fill has three donors when one marker is missing). The mapping file
(:func:`mapping_dict`) says this in ``collector.mocap.mapping``'s format, so mapping the
markers recovers the marked joints exactly.

Subjects, as Vicon would name them: ``Fighter:`` (body), ``Sword:`` (the character's blade),
``Opponent:`` (the player's blade). Short labels are unique across subjects.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from collector.synth.body import BLADE_M, GRIP_M
from collector.synth.kinematics import perpendicular, unit
from collector.synth.motion import OPPONENT_BLADE_M
from touche.skeleton import Skeleton

SWORD_FRAMES = ("sword", "opponent_sword")


@dataclass(frozen=True)
class MarkerDef:
    label: str  # short label
    subject: str
    frame: str  # a joint name, "sword" or "opponent_sword"
    offset: tuple[float, float, float]  # in that frame, metres

    @property
    def full_label(self) -> str:
        return f"{self.subject}:{self.label}"


@dataclass(frozen=True)
class SegmentDef:
    joint: str
    prefix: str
    pair_axis: str  # axis of the symmetric pair
    pair_half: float  # half the pair's spacing
    third: tuple[float, float, float]  # in the plane of the pair axis and the second axis
    second_axis: str
    fourth: tuple[float, float, float]
    centre: tuple[float, float, float] = (0.0, 0.0, 0.0)  # where the pair sits (the joint + this)


def _segments() -> list[SegmentDef]:
    segs = [
        SegmentDef("hips", "PEL", "x", 0.12, (0.0, 0.0, 0.10), "z", (-0.05, 0.06, -0.10)),
        SegmentDef("spine1", "SPN", "x", 0.10, (0.0, 0.0, -0.11), "z", (0.05, 0.05, -0.11)),
        SegmentDef("spine2", "CHE", "x", 0.11, (0.0, 0.0, 0.11), "z", (-0.08, 0.02, -0.11), centre=(0.0, 0.10, 0.0)),
        SegmentDef("head", "HED", "x", 0.08, (0.0, 0.0, 0.10), "z", (0.04, 0.14, -0.08), centre=(0.0, 0.08, 0.0)),
    ]
    for side, sx, s in (("left", 1.0, "L"), ("right", -1.0, "R")):
        segs += [
            SegmentDef(f"{side}_arm", f"{s}UA", "z", 0.05, (sx * 0.14, 0.0, 0.0), "x", (sx * 0.10, -0.05, -0.03)),
            SegmentDef(f"{side}_forearm", f"{s}FA", "z", 0.04, (sx * 0.13, 0.0, 0.0), "x", (sx * 0.09, 0.04, 0.03)),
            SegmentDef(f"{side}_hand", f"{s}HA", "z", 0.03, (sx * 0.08, 0.0, 0.0), "x", (sx * 0.05, 0.03, -0.02)),
            SegmentDef(f"{side}_upleg", f"{s}TH", "x", 0.06, (0.0, -0.22, 0.0), "y", (sx * 0.07, -0.15, 0.05)),
            SegmentDef(f"{side}_leg", f"{s}SH", "x", 0.05, (0.0, -0.20, 0.0), "y", (sx * 0.06, -0.12, 0.05)),
            SegmentDef(f"{side}_foot", f"{s}FT", "x", 0.04, (0.0, 0.0, 0.12), "z", (sx * 0.02, -0.03, -0.05)),
        ]
    return segs


SEGMENTS = _segments()


def _seg_markers(seg: SegmentDef) -> list[MarkerDef]:
    k = "xyz".index(seg.pair_axis)
    c = np.array(seg.centre)
    a, b = c.copy(), c.copy()
    a[k] += seg.pair_half
    b[k] -= seg.pair_half
    names = ("P", "N", "C", "D")  # positive and negative ends of the pair, the third, the fourth
    offs = (a, b, c + np.array(seg.third), np.array(seg.fourth))
    return [
        MarkerDef(f"{seg.prefix}_{n}", "Fighter", seg.joint, tuple(float(x) for x in o)) for n, o in zip(names, offs)
    ]


def _sword_markers(frame: str, prefix: str, subject: str, blade: float) -> list[MarkerDef]:
    # in the sword's frame: blade along +Z from the hilt
    return [
        MarkerDef(f"{prefix}_TIP", subject, frame, (0.0, 0.0, blade)),
        MarkerDef(f"{prefix}_H1", subject, frame, (0.03, 0.0, -0.02)),
        MarkerDef(f"{prefix}_H2", subject, frame, (-0.03, 0.0, 0.02)),
        MarkerDef(f"{prefix}_MID", subject, frame, (0.0, 0.02, 0.55 * blade)),
    ]


def marker_set() -> list[MarkerDef]:
    out: list[MarkerDef] = []
    for seg in SEGMENTS:
        out += _seg_markers(seg)
    out += _sword_markers("sword", "SWD", "Sword", BLADE_M)
    out += _sword_markers("opponent_sword", "OPP", "Opponent", OPPONENT_BLADE_M)
    return out


def clusters() -> list[list[str]]:
    """Short labels of each rigid group (a segment or a sword)."""
    groups: dict[str, list[str]] = {}
    for m in marker_set():
        groups.setdefault(m.frame, []).append(m.label)
    return list(groups.values())


def sword_frames(clip, skeleton: Skeleton) -> dict[str, Rotation]:
    """Frames of both blades: +Z along the blade; the character's is its right hand's."""
    hand = Rotation.from_quat(clip.joint_rot[:, skeleton.index("right_hand")].astype(np.float64))
    d = unit(clip.opponent_sword[:, 0] - clip.opponent_sword[:, 1])
    x = perpendicular(np.cross([0.0, 1.0, 0.0], d), d, np.array([1.0, 0.0, 0.0]))
    y = np.cross(d, x)
    opp = Rotation.from_matrix(np.stack([x, y, d], axis=-1))
    return {"sword": hand, "opponent_sword": opp}


def markers_of_clip(clip, skeleton: Skeleton, markers: list[MarkerDef] | None = None) -> np.ndarray:
    """(N, M, 3) true marker positions of a clip (its frames, character space, metres)."""
    markers = markers or marker_set()
    frames = sword_frames(clip, skeleton)
    hilt = {
        "sword": clip.sword[:, 1].astype(np.float64),
        "opponent_sword": clip.opponent_sword[:, 1].astype(np.float64),
    }
    out = np.empty((clip.n_frames, len(markers), 3))
    rots = {}
    for k, m in enumerate(markers):
        if m.frame in SWORD_FRAMES:
            out[:, k] = hilt[m.frame] + frames[m.frame].apply(np.tile(m.offset, (clip.n_frames, 1)))
            continue
        j = skeleton.index(m.frame)
        if j not in rots:
            rots[j] = Rotation.from_quat(clip.joint_rot[:, j].astype(np.float64))
        out[:, k] = clip.joint_pos[:, j] + rots[j].apply(np.tile(m.offset, (clip.n_frames, 1)))
    return out


def mapping_dict(height_m: float = 1.75) -> dict:
    """The marker set's mapping file, in ``collector.mocap.mapping``'s format (``docs/mocap-import.md``)."""
    joints: dict[str, dict] = {}
    for seg in SEGMENTS:
        p, n, c = (f"{seg.prefix}_{x}" for x in ("P", "N", "C"))
        spec: dict = {"markers": [p, n]}
        if any(seg.centre):
            spec["offset"] = [-x for x in seg.centre]
        third = np.array(seg.third)
        k2 = "xyz".index(seg.second_axis)
        towards = third[k2] >= 0
        spec["axes"] = {
            seg.pair_axis: [[n], [p]],
            seg.second_axis: [[p, n], [c]] if towards else [[c], [p, n]],
        }
        joints[seg.joint] = spec
    for j in ("spine", "neck", "head_end", "left_shoulder", "right_shoulder", "left_toe", "right_toe"):
        joints[j] = {"derive": "rest"}
    return {
        "format": "touche-mapping",
        "version": 1,
        "name": f"synthetic studio, {len(marker_set())} markers (collector.synth.markerset)",
        "source": "markers",
        "up_axis": "Z",
        "subject": "",
        "height_m": height_m,
        "joints": joints,
        "sword": {"tip": ["SWD_TIP"], "hilt": ["SWD_H1", "SWD_H2"]},
        "opponent_sword": {"tip": ["OPP_TIP"], "hilt": ["OPP_H1", "OPP_H2"]},
        "root": {"mode": "floor_between_feet", "feet": ["left_foot", "right_foot"], "floor": 0.0},
    }


def bvh_mapping_dict() -> dict:
    """A mapping of the studio's BVH (our own joint names; the blade from the right hand)."""
    from touche.skeleton import JOINTS

    joints: dict = {j: j for j in JOINTS[1:]}
    return {
        "format": "touche-mapping",
        "version": 1,
        "name": "synthetic studio BVH (24-joint skeleton, hips as the BVH root)",
        "source": "bvh",
        "units": "cm",
        "up_axis": "Y",
        "forward_axis": "Z",
        "joints": joints,
        "sword": {
            "from_joint": "right_hand",
            "blade_m": BLADE_M,
            "direction": [0.0, 0.0, 1.0],
            "hilt_offset": [0.0, -GRIP_M, 0.0],
        },
        "opponent_sword": None,
    }
