"""The import pipeline and ``touche import-mocap``, end to end, on real and synthetic files."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from collector.mocap.bvh import write_bvh
from collector.mocap.c3d import read_c3d
from collector.mocap.importer import ImportOptions, Take, import_manifest, import_take, load_manifest
from collector.mocap.mapping import load_mapping
from studio.cli import main
from tests.mocap.import_fixtures import REST, SPEED, J, write_take
from touche.data import Dataset
from touche.skeleton import JOINTS, PARENTS, default_skeleton

pytest.importorskip("collector.mocap.clean")


def test_every_shared_file_imports_or_fails_in_one_line(shared_data, tmp_path, capsys):
    files = sorted(p for p in shared_data.rglob("*") if p.suffix.lower() in (".c3d", ".bvh") or p.name.endswith("trajectories.csv"))
    assert len(files) >= 14
    report = tmp_path / "report.json"
    rc = main(["import-mocap", *map(str, files), "--report", str(report), "--quiet"])
    out, err = capsys.readouterr()
    assert rc == 2  # the broken file
    err_lines = err.strip().splitlines()
    assert len(err_lines) == 1 and "bad_parameter_section.c3d" in err_lines[0] and "Traceback" not in err
    doc = json.loads(report.read_text())
    status = {f["file"].rsplit("/", 1)[-1]: f["status"] for f in doc["files"]}
    assert status.pop("bad_parameter_section.c3d") == "error"
    assert set(status.values()) == {"ok"}
    assert f"{len(files) - 1} of {len(files)} files imported" in out


def test_vicon_c3d_and_csv_clean_to_the_same_markers(shared_data):
    folder = shared_data / "vicon-nexus"
    a = import_take(Take(folder / "Vicon.c3d"), ImportOptions())
    b = import_take(Take(folder / "Vicon-trajectories.csv"), ImportOptions())
    assert a.ok and b.ok
    assert a.cleaned.labels == b.cleaned.labels and a.cleaned.rate == b.cleaned.rate == 30.0
    np.testing.assert_array_equal(a.cleaned.missing, b.cleaned.missing)
    # metres; the CSV's 6 printed digits (<= 5e-3 mm) are all that differs
    assert np.nanmax(np.abs(a.cleaned.positions - b.cleaned.positions)) < 1e-5
    assert a.report["summary"]["gaps"] == b.report["summary"]["gaps"] > 0


def test_synthetic_take_to_mocap_file_with_a_known_answer(tmp_path, capsys):
    c3d, mapping = write_take(tmp_path)
    out, report = tmp_path / "mocap.h5", tmp_path / "report.json"
    rc = main(["import-mocap", str(c3d), "--mapping", str(mapping), "--fps", "30", "--kind", "walk",
               "--out", str(out), "--report", str(report), "--c3d-out", str(tmp_path / "clean.c3d")])
    printed = capsys.readouterr().out
    assert rc == 0, printed
    assert "filled spline 6" in printed and "mapping mapping.json" in printed
    with Dataset.open(out) as ds:
        ds.check()
        assert ds.skeleton.joints == JOINTS
        clip = ds.read_clip("walk")
    assert clip.kind == "walk" and clip.fps == 30.0 and clip.n_frames == 36
    assert clip.cleaning["summary"]["filled_spline"] == 6
    np.testing.assert_allclose(clip.joint_pos[0], REST, atol=1e-3)
    np.testing.assert_allclose(clip.joint_pos[:, 0, 2], SPEED * clip.t, atol=2e-3)  # walks along +Z
    assert Rotation.from_quat(clip.joint_rot[0]).magnitude().max() < 1e-3
    np.testing.assert_allclose(clip.sword[0, 1], REST[J["right_hand"]], atol=1e-3)
    np.testing.assert_allclose(clip.opponent_sword[0, 1], REST[J["head"]] + [0, 0.2, 1.2], atol=1e-3)
    # the cleaned markers back as C3D: source rate, units and axes, gap filled
    back, src = read_c3d(tmp_path / "clean.c3d"), read_c3d(c3d)
    assert (back.rate, back.units, back.n_frames, back.labels) == (100.0, "mm", 120, src.labels)
    assert not back.missing.any()
    ok = ~src.missing
    assert np.abs(back.positions[ok] - src.positions[ok]).max() < 2.0  # mm, the 10 Hz low-pass
    doc = json.loads(report.read_text())
    assert doc["ok"] == 1 and doc["files"][0]["clip"] == "walk"
    assert main(["info", str(out)]) == 0
    assert "walk 1" in capsys.readouterr().out


def test_c3d_out_folder_for_several_files(tmp_path, capsys):
    a, _ = write_take(tmp_path, "a.c3d", n=60)
    b, _ = write_take(tmp_path, "b.c3d", n=60)
    rc = main(["import-mocap", str(a), str(b), "--c3d-out", str(tmp_path / "clean"), "--quiet"])
    assert rc == 0, capsys.readouterr()
    assert sorted(p.name for p in (tmp_path / "clean").iterdir()) == ["a.c3d", "b.c3d"]
    assert read_c3d(tmp_path / "clean" / "b.c3d").n_frames == 60
    rc = main(["import-mocap", str(a), str(b), "--c3d-out", str(tmp_path / "one.c3d")])
    assert rc == 2 and "give a folder" in capsys.readouterr().err


def test_raw_reader_output_maps_like_cleaned_markers(tmp_path):
    from collector.mocap.mapping import map_markers

    c3d, mapping = write_take(tmp_path, gaps=False)
    raw = read_c3d(c3d)  # millimetres, Z up
    direct = map_markers(raw, load_mapping(mapping))
    np.testing.assert_allclose(direct.joint_pos[0], REST, atol=1e-5)
    np.testing.assert_allclose(direct.joint_pos[-1, 0, 2], SPEED * 119 / 100, atol=1e-5)


def test_manifest_with_kinds_directions_and_a_bvh_take(tmp_path, capsys):
    write_take(tmp_path / "takes")
    q = np.zeros((10, 24, 4))
    q[..., 3] = 1.0
    write_bvh(tmp_path / "takes" / "idle.bvh", JOINTS, PARENTS, default_skeleton().offsets * 100.0, q, np.zeros((10, 3)), 1 / 60)
    bvh_map = {"format": "touche-mapping", "version": 1, "source": "bvh", "units": "cm",
               "joints": {n: n for n in JOINTS[1:]}, "sword": None, "opponent_sword": None}
    (tmp_path / "takes" / "bvh_map.json").write_text(json.dumps(bvh_map))
    manifest = {"mapping": "mapping.json", "takes": [
        {"file": "walk.c3d", "kind": "defence", "direction": "up_left", "name": "block_ul"},
        {"file": "walk.c3d", "kind": "attack", "direction": 3, "start": 0.2, "stop": 0.8},
        {"file": "idle.bvh", "kind": "idle", "mapping": "bvh_map.json"},
    ]}
    (tmp_path / "takes" / "manifest.json").write_text(json.dumps(manifest))
    out = tmp_path / "mocap.h5"
    rc = main(["import-mocap", "--manifest", str(tmp_path / "takes" / "manifest.json"), "--out", str(out), "--quiet"])
    assert rc == 0, capsys.readouterr()
    with Dataset.open(out) as ds:
        clips = {c.name: c for c in ds.clips()}
    assert set(clips) == {"block_ul", "walk", "idle"}
    assert (clips["block_ul"].kind, clips["block_ul"].direction) == ("defence", 8)
    assert (clips["walk"].kind, clips["walk"].direction, clips["walk"].n_frames) == ("attack", 3, 18)
    assert clips["idle"].kind == "idle" and clips["idle"].n_frames == 5  # 60 -> 30 fps
    assert clips["idle"].attrs == {"sword": "absent", "opponent_sword": "absent"}
    takes, glob = load_manifest(tmp_path / "takes" / "manifest.json")
    assert len(takes) == 3 and glob["mapping"].name == "test joints"
    results = import_manifest(tmp_path / "takes" / "manifest.json", tmp_path / "again.h5", report=tmp_path / "r.json")
    assert [r.clip.name for r in results] == ["block_ul", "walk", "idle"]
    assert json.loads((tmp_path / "r.json").read_text())["ok"] == 3


def test_cleaning_options_from_the_command_line(tmp_path, capsys):
    c3d, _ = write_take(tmp_path)
    cfg = tmp_path / "clean.toml"
    cfg.write_text("[clean]\nspline_max_gap = 3\n")
    report = tmp_path / "r.json"
    rc = main(["import-mocap", str(c3d), "--clean-config", str(cfg), "--clean", "lowpass_hz=null", "--report", str(report), "--quiet"])
    assert rc == 0, capsys.readouterr()
    summary = json.loads(report.read_text())["files"][0]["report"]
    assert summary["config"]["lowpass_hz"] is None and summary["config"]["spline_max_gap"] == 3
    assert summary["summary"]["filled_spline"] == 0  # the 6-frame gap is longer than 3
    (tmp_path / "m.json").write_text(json.dumps({"clean": "clean.toml", "takes": [{"file": c3d.name}]}))
    (result,) = import_manifest(tmp_path / "m.json")
    assert result.report["config"]["spline_max_gap"] == 3 and result.report["config"]["target_rate"] == 30.0
    rc = main(["import-mocap", str(c3d), "--clean", "nonsense=1"])
    err = capsys.readouterr().err
    assert rc == 2 and "nonsense" in err and len(err.strip().splitlines()) == 1


def test_bandai_slash_maps_onto_the_skeleton(shared_data, tmp_path, capsys):
    out = tmp_path / "bandai.h5"
    rc = main(["import-mocap", str(shared_data / "bvh" / "dataset-1_slash_normal_001.bvh"), "--mapping", "bandai_namco",
               "--kind", "attack", "--direction", "down", "--out", str(out)])
    assert rc == 0, capsys.readouterr()
    with Dataset.open(out) as ds:
        ds.check()
        (clip,) = list(ds.clips())
    assert clip.n_joints == 24 and clip.n_frames == 402 and clip.direction == 5
    assert clip.problems() == []


@pytest.mark.parametrize(
    "args, message",
    [
        (["--out", "x.h5"], "--out needs --mapping"),
        (["--mapping", "no_such_mapping"], "no such mapping file"),
    ],
)
def test_command_line_errors_are_one_line(tmp_path, capsys, args, message):
    c3d, _ = write_take(tmp_path)
    rc = main(["import-mocap", str(c3d), *args])
    err = capsys.readouterr().err
    assert rc == 2 and message in err and len(err.strip().splitlines()) == 1


def test_take_errors_name_the_file(tmp_path, shared_data):
    c3d, mapping = write_take(tmp_path)
    bvh_mapping = load_mapping("bandai_namco")
    r = import_take(Take(c3d), ImportOptions(mapping=bvh_mapping))
    assert not r.ok and str(c3d) in r.error and "for BVH" in r.error
    odd = tmp_path / "take.fbx"
    odd.write_text("x")
    r = import_take(Take(odd), ImportOptions())
    assert not r.ok and "unknown file type .fbx" in r.error
    r = import_take(Take(shared_data / "tracked-devices" / "C3DRotationExample.c3d"), ImportOptions(mapping=load_mapping(mapping)))
    assert not r.ok and "no markers" in r.error and "ROTATION" in r.error
