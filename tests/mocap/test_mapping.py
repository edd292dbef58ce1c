"""Skeleton mapping: known answers from a posed rest skeleton, the file format, BVH name maps."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from collector.mocap.bvh import read_bvh, write_bvh
from collector.mocap.mapping import (
    MappingError,
    builtin_mappings,
    frame_from_axes,
    load_mapping,
    map_bvh,
    map_markers,
    mapping_from_dict,
    swing,
)
from collector.mocap.markers import Markers
from touche.skeleton import JOINTS, PARENTS, default_skeleton

SK = default_skeleton()
REST = SK.rest_positions()
J = {n: i for i, n in enumerate(JOINTS)}


def _subtree(j: int) -> list[int]:
    out = [j]
    for i, p in enumerate(PARENTS):
        if p in out and i not in out:
            out.append(i)
    return out


def _posed_frames() -> tuple[np.ndarray, Rotation, np.ndarray]:
    """(3, J, 3) world poses: rest; rest 0.5 m forward; left forearm pointing up."""
    f0 = REST.copy()
    f1 = REST + [0.0, 0.0, 0.5]
    f2 = REST.copy()
    elbow = REST[J["left_forearm"]]
    for i in _subtree(J["left_forearm"]):
        f2[i] = elbow + Rotation.from_euler("z", 90, degrees=True).apply(REST[i] - elbow)
    world = Rotation.from_euler("y", 40, degrees=True)
    move = np.array([2.0, 0.0, -1.0])
    frames = np.stack([f0, f1, f2])
    return world.apply(frames.reshape(-1, 3)).reshape(frames.shape) + move, world, move


def _markers_and_mapping():
    poses, world, _ = _posed_frames()
    names = [f"J_{n}" for n in JOINTS[1:]]
    hipf = poses[:, J["hips"]] + world.apply([0.0, 0.0, 0.1])
    tip = poses[:, J["right_hand"]] + world.apply([0.0, 0.0, 0.9])
    hilt = poses[:, J["right_hand"]]
    pos = np.concatenate([poses[:, 1:], hipf[:, None], tip[:, None], hilt[:, None]], axis=1)
    markers = Markers(pos, tuple(f"actor:{n}" for n in names) + ("actor:HIPF", "actor:SW_TIP", "actor:SW_HILT"), rate=30.0, units="m")
    joints = {n: {"markers": [f"J_{n}"]} for n in JOINTS[1:] if n != "head_end"}
    joints["hips"]["axes"] = {"x": [["J_right_upleg"], ["J_left_upleg"]], "z": [["J_hips"], ["HIPF"]]}
    joints["head_end"] = {"derive": "rest"}
    doc = {
        "format": "touche-mapping", "version": 1, "source": "markers", "up_axis": "Y", "joints": joints,
        "sword": {"tip": ["SW_TIP"], "hilt": {"markers": ["SW_HILT"], "along": 0.1}},
        "opponent_sword": None,
    }
    return markers, mapping_from_dict(doc, "test.json"), doc


def test_known_answer_from_markers():
    markers, mapping, _ = _markers_and_mapping()
    out = map_markers(markers, mapping)
    pos, rot, sword, opp = out
    assert pos.shape == (3, 24, 3) and rot.shape == (3, 24, 4)
    assert out.skeleton.rest_positions()[:, 1].max() == pytest.approx(1.75, abs=1e-6)
    # frame 0: the rest pose in character space, every rotation the identity
    np.testing.assert_allclose(pos[0], REST, atol=1e-9)
    assert Rotation.from_quat(rot[0]).magnitude().max() < 1e-6  # float32 skeleton offsets
    # frame 1: 0.5 m forward (+Z in character space), still at rest
    np.testing.assert_allclose(pos[1], REST + [0, 0, 0.5], atol=1e-9)
    np.testing.assert_allclose(pos[1, 0], [0, 0, 0.5], atol=1e-9)
    # frame 2: the left forearm (and the hand, which has no child) turned 90 deg about +Z
    for name in ("left_forearm", "left_hand"):
        r = Rotation.from_quat(rot[2, J[name]])
        assert (r * Rotation.from_euler("z", 90, degrees=True).inv()).magnitude() < 1e-6, name
    assert Rotation.from_quat(rot[2, J["left_arm"]]).magnitude() < 1e-6
    # blade from markers, the hilt moved 0.1 m towards the tip; no opponent
    np.testing.assert_allclose(sword[0, 0], REST[J["right_hand"]] + [0, 0, 0.9], atol=1e-9)
    np.testing.assert_allclose(sword[0, 1], REST[J["right_hand"]] + [0, 0, 0.1], atol=1e-9)
    assert np.all(opp == 0) and out.info["absent"] == ["opponent_sword"]
    assert out.info["derived_from_rest"] == ["head_end"]


def test_gaps_are_interpolated_and_reported():
    markers, mapping, _ = _markers_and_mapping()
    pos = markers.positions.copy()
    pos[1, markers.index("J_spine")] = np.nan
    out = map_markers(markers.replace(positions=pos), mapping)
    assert out.info["frames_interpolated"] == {"J_spine": 1}
    assert np.isfinite(out.joint_pos).all()
    pos[:, markers.index("J_spine")] = np.nan
    with pytest.raises(MappingError, match="J_spine"):
        map_markers(markers.replace(positions=pos), mapping)


def test_offsets_in_the_frame_of_the_nearest_axes():
    markers, _, doc = _markers_and_mapping()
    doc = json.loads(json.dumps(doc))
    # the left hip joint given by the hips' centroid plus an offset in the pelvis frame
    doc["joints"]["left_upleg"] = {"markers": ["J_hips"], "offset": list(SK.offsets[J["left_upleg"]].astype(float))}
    out = map_markers(markers, mapping_from_dict(doc, "x.json"))
    np.testing.assert_allclose(out.joint_pos[:, J["left_upleg"]], REST[J["left_upleg"]] + [[0, 0, 0], [0, 0, 0.5], [0, 0, 0]], atol=1e-6)


def test_blade_from_a_hand_joint():
    markers, _, doc = _markers_and_mapping()
    doc["sword"] = {"from_joint": "right_hand", "blade_m": 0.8, "direction": [0, 0, 2], "hilt_offset": [-0.08, 0, 0]}
    out = map_markers(markers, mapping_from_dict(doc, "x.json"))
    hand = REST[J["right_hand"]]
    np.testing.assert_allclose(out.sword[0], [hand + [-0.08, 0, 0.8], hand + [-0.08, 0, 0]], atol=1e-9)


def test_two_handed_blade_aims_through_both_hands():
    markers, _, doc = _markers_and_mapping()
    lh, rh = REST[J["left_hand"]], REST[J["right_hand"]]  # 1.4 m apart in the T-pose
    doc["sword"] = {"from_joint": "right_hand", "blade_m": 1.0, "aim": ["left_hand", "right_hand"], "aim_max_m": 2.0, "hilt_along": 0.1}
    out = map_markers(markers, mapping_from_dict(doc, "x.json"))
    d = (rh - lh) / np.linalg.norm(rh - lh)
    np.testing.assert_allclose(out.sword[0], [rh + 1.1 * d, rh + 0.1 * d], atol=1e-9)
    doc["sword"]["aim_max_m"] = 0.5  # hands too far apart: the hand frame's direction (+Z)
    out = map_markers(markers, mapping_from_dict(doc, "x.json"))
    np.testing.assert_allclose(out.sword[0], [rh + [0, 0, 1.1], rh + [0, 0, 0.1]], atol=1e-9)


def test_missing_markers_are_named():
    markers, mapping, _ = _markers_and_mapping()
    keep = [i for i, s in enumerate(markers.short_labels) if s not in ("J_neck", "SW_TIP")]
    sub = markers.replace(positions=markers.positions[:, keep], labels=[markers.labels[i] for i in keep], residuals=None, subjects=None)
    with pytest.raises(MappingError, match="J_neck, SW_TIP"):
        map_markers(sub, mapping)


def test_subjects_pick_among_duplicate_labels():
    markers, mapping, doc = _markers_and_mapping()
    other = markers.replace(labels=[lab.replace("actor:", "ghost:") for lab in markers.labels], subjects=None)
    both = Markers(np.concatenate([markers.positions, other.positions * 1.2], axis=1), markers.labels + other.labels, rate=30.0, units="m")
    with pytest.raises(MappingError, match="several subjects \\(actor, ghost\\)"):
        map_markers(both, mapping)
    doc["subject"] = "actor"
    np.testing.assert_allclose(map_markers(both, mapping_from_dict(doc, "s.json")).joint_pos[0], REST, atol=1e-9)
    doc["subject"] = "ghost"  # the same pose, 1.2 times larger
    np.testing.assert_allclose(map_markers(both, mapping_from_dict(doc, "s.json")).joint_pos[0], REST * 1.2, atol=1e-9)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"format": "other"}, "not a mapping file"),
        ({"version": 2}, "version"),
        ({"source": "video"}, "source"),
        ({"joints": {"elbow": ["A"]}}, "unknown joint 'elbow'"),
        ({"joints": {"hips": {"markers": ["A"], "axes": {"x": [["A"], ["B"]]}}}}, "exactly two"),
        ({"sword": {"tip": ["A"]}}, "tip and hilt"),
        ({"sword": {"from_joint": "sword_hand"}}, "from_joint"),
    ],
)
def test_bad_mapping_files(change, message):
    doc = {"format": "touche-mapping", "version": 1, "source": "markers", "joints": {"hips": ["A"]}}
    doc.update(change)
    with pytest.raises(MappingError, match=message):
        mapping_from_dict(doc, "m.json")


def test_load_mapping_errors(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    with pytest.raises(MappingError, match="not valid JSON"):
        load_mapping(p)
    with pytest.raises(MappingError, match="no such mapping file"):
        load_mapping(tmp_path / "absent.json")


def test_frame_helpers():
    R = frame_from_axes("x", np.array([[0.0, 0, 1]]), "y", np.array([[0.0, 1, 0.3]]))[0]
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R[:, 0], [0, 0, 1])
    np.testing.assert_allclose(R[:, 2], [-1, 0, 0], atol=1e-12)  # x cross y
    S = swing(np.array([[1.0, 0, 0], [1.0, 0, 0]]), np.array([[-1.0, 0, 0], [0, 2.0, 0]]))
    np.testing.assert_allclose(S[0] @ [1, 0, 0], [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(S[1] @ [1, 0, 0], [0, 1, 0], atol=1e-12)


def test_bvh_of_our_own_skeleton_maps_back(tmp_path):
    T = 4
    q = np.zeros((T, 24, 4))
    q[..., 3] = 1.0
    root = np.zeros((T, 3))
    root[:, 2] = np.linspace(0, 30, T)  # walks 30 cm forward, centimetres
    write_bvh(tmp_path / "ours.bvh", JOINTS, PARENTS, SK.offsets * 100, q, root, 1 / 30)
    clip = read_bvh(tmp_path / "ours.bvh")
    doc = {"format": "touche-mapping", "version": 1, "source": "bvh", "units": "cm",
           "joints": {n: n for n in JOINTS[1:]}, "root": {"floor": 0.0}, "sword": None}
    out = map_bvh(clip, mapping_from_dict(doc, "ours.json"))
    np.testing.assert_allclose(out.joint_pos[0], REST, atol=1e-5)
    np.testing.assert_allclose(out.joint_pos[-1, 0], [0, 0, 0.3], atol=1e-5)
    assert Rotation.from_quat(out.joint_rot.reshape(-1, 4)).magnitude().max() < 1e-5


def test_shipped_mappings_load():
    names = builtin_mappings()
    assert {"bandai_namco", "cmu", "mixamo", "vicon_shogun", "vicon_plug_in_gait"} <= set(names)
    for n in names:
        m = load_mapping(n)
        assert m.source == ("markers" if n == "vicon_plug_in_gait" else "bvh")
        assert m.sword is not None and m.sword.from_hand


@pytest.mark.parametrize("name, mapping", [("dataset-1_slash_normal_001.bvh", "bandai_namco"), ("test_freebvh.bvh", "mixamo"), ("test_mocapbank.bvh", "mocapbank")])
def test_real_bvh_maps_onto_the_24_joints(shared_data, name, mapping):
    clip = read_bvh(shared_data / "bvh" / name)
    out = map_bvh(clip, load_mapping(mapping))
    pos, rot, sword, _ = out
    assert pos.shape == (clip.n_frames, 24, 3) and np.isfinite(pos).all()
    np.testing.assert_allclose(np.linalg.norm(rot, axis=-1), 1.0, atol=1e-9)
    assert 1.3 < out.skeleton.rest_positions()[:, 1].max() < 2.0
    np.testing.assert_allclose(pos[0, 0], 0.0, atol=1e-9)  # character space of the first frame
    head, hips = pos[:, J["head"], 1], pos[:, J["hips"], 1]
    assert np.all(head > hips) and np.median(head - hips) > 0.3 and np.median(hips) > 0.6
    feet = pos[:, [J["left_foot"], J["right_foot"]], 1]
    assert feet.min() > -0.05 and np.median(feet) < 0.25
    np.testing.assert_allclose(np.linalg.norm(sword[:, 0] - sword[:, 1], axis=-1), 0.95, atol=1e-6)
    # the character faces +Z at the start: its left (+X) is where the left hip is
    assert pos[0, J["left_upleg"], 0] > pos[0, J["right_upleg"], 0]
    # rotations from the file, aligned to our rest pose: each turns its rest bone onto the bone
    rest = out.skeleton.rest_positions()
    for a, b in (("left_arm", "left_forearm"), ("right_forearm", "right_hand"), ("left_leg", "left_foot"), ("neck", "head")):
        bone = pos[:, J[b]] - pos[:, J[a]]
        pred = Rotation.from_quat(rot[:, J[a]]).apply(rest[J[b]] - rest[J[a]])
        cos = np.sum(bone * pred, axis=1) / np.linalg.norm(bone, axis=1) / np.linalg.norm(pred, axis=1)
        assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 1.0, (name, a)


def test_plug_in_gait_markers_map_onto_the_skeleton(shared_data):
    from collector.mocap.c3d import read_c3d
    from collector.mocap.clean import CleanConfig, clean

    raw = read_c3d(shared_data / "vicon-pig" / "PiG_Calibration-FlatFoot-Hole.c3d")  # a T-pose, 33% missing
    markers, _ = clean(raw, CleanConfig(up_axis="Z", target_rate=30.0))
    out = map_markers(markers, load_mapping("vicon_plug_in_gait"))
    pos = out.joint_pos
    assert np.isfinite(pos).all() and 1.5 < out.skeleton.rest_positions()[:, 1].max() < 2.0
    assert np.all(pos[:, J["left_hand"], 0] > 0.4) and np.all(pos[:, J["right_hand"], 0] < -0.4)  # arms out, left is +X
    assert np.all(np.abs(pos[:, J["left_hand"], 1] - pos[:, J["left_arm"], 1]) < 0.35)
    assert np.all(pos[:, J["head"], 1] > pos[:, J["spine2"], 1]) and np.all(pos[:, J["spine2"], 1] > pos[:, J["hips"], 1])
    assert np.all(np.abs(pos[:, [J["left_foot"], J["right_foot"]], 1] - 0.075) < 0.05)  # ankles above the floor


def test_clip_to_bvh_and_back(tmp_path):
    # a posed clip of our skeleton -> BVH (local rotations, pelvis channels) -> read -> map
    from collector.mocap.bvh import write_skeleton_bvh

    markers, mapping, _ = _markers_and_mapping()
    out = map_markers(markers, mapping)
    pos = out.joint_pos.copy()
    pos[:, 1:, 1] -= 0.05 * np.arange(3)[:, None]  # the pelvis (and all above) crouches
    write_skeleton_bvh(tmp_path / "clip.bvh", out.skeleton, pos, out.joint_rot, 30.0)
    clip = read_bvh(tmp_path / "clip.bvh")
    assert clip.joints == JOINTS and len(clip.channels[J["hips"]]) == 6
    gp, _ = clip.fk()
    # rigid bones: positions come back where the rotations and offsets put them
    np.testing.assert_allclose(gp[0] / 100.0, pos[0], atol=1e-5)
    back = map_bvh(clip, load_mapping("touche_skeleton"))
    np.testing.assert_allclose(back.joint_pos[0], pos[0], atol=1e-5)
    np.testing.assert_allclose(back.joint_pos[:, J["hips"], 1], pos[:, J["hips"], 1], atol=1e-5)
    # the file's rotations come through (same rest pose: no alignment needed), twist included
    d = Rotation.from_quat(back.joint_rot.reshape(-1, 4)) * Rotation.from_quat(out.joint_rot.reshape(-1, 4)).inv()
    assert d.magnitude().max() < 1e-4
    assert back.info["rotations"] == "source"


@pytest.mark.parametrize("trial", ["Full", "Hole", "One"])
def test_plug_in_gait_joint_centres_match_the_models_own_outputs(shared_data, trial):
    """Our Plug-in Gait centres against the segment points Plug-in Gait wrote into the same file
    (LFEP = hip, LFEO = knee, LTIO = ankle, LCLO = shoulder, LHUO = elbow, LRAO = wrist)."""
    import dataclasses

    from collector.mocap.c3d import read_c3d
    from collector.mocap.plug_in_gait import compare_with_bones, estimate_marker_diameter, joint_centres

    raw = read_c3d(shared_data / "vicon-pig" / f"PiG_Calibration-FlatFoot-{trial}.c3d")
    assert estimate_marker_diameter(raw) == 16.0  # these trials were modelled with 16 mm markers
    exact = compare_with_bones(raw, joint_centres(raw, marker_diameter_mm=16.0))
    assert len(exact) == 12 and max(v["max"] for v in exact.values()) < 0.01  # mm
    default = compare_with_bones(raw)  # Vicon's default 14 mm markers: a millimetre off
    assert all(0.9 < v["mean"] < 1.2 for v in default.values())
    # the mapping places our joints there: the femur as long as Plug-in Gait's
    mapping = load_mapping("vicon_plug_in_gait")
    mapping = dataclasses.replace(mapping, raw={**mapping.raw, "marker_diameter_mm": 16.0})
    out = map_markers(raw, mapping)
    femur = np.linalg.norm(out.joint_pos[:, J["left_upleg"]] - out.joint_pos[:, J["left_leg"]], axis=-1)
    pig = np.linalg.norm(raw.model_outputs["LFEP"] - raw.model_outputs["LFEO"], axis=-1) / 1000.0
    ok = np.isfinite(pig) & ~np.isnan(raw.positions[:, raw.index("RASI"), 0])
    np.testing.assert_allclose(femur[ok], pig[ok], atol=1e-5)


def test_plug_in_gait_mapping_needs_the_subjects_measurements(shared_data):
    from collector.mocap.c3d import read_c3d

    raw = read_c3d(shared_data / "vicon-pig" / "PiG_Calibration-FlatFoot-Full.c3d")
    bare = raw.replace(meta={k: v for k, v in raw.meta.items() if k != "processing"})
    with pytest.raises(MappingError, match="needs the subject's LLEGLENGTH"):
        map_markers(bare, load_mapping("vicon_plug_in_gait"))
