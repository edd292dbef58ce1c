"""The synthetic studio writes real files whose import recovers the ground truth."""

from __future__ import annotations

import json

import numpy as np
import pytest

from collector.mocap.bvh import read_bvh
from collector.mocap.c3d import read_c3d
from collector.mocap.clean import clean
from collector.mocap.importer import import_manifest
from collector.mocap.mapping import load_mapping, map_markers, mapping_from_dict
from collector.mocap.markers import Markers
from collector.synth.faults import FaultConfig, inject
from collector.synth.fighter import generate_clips
from collector.synth.markerset import mapping_dict, marker_set, markers_of_clip
from collector.synth.score import score_take, truth_in_room
from collector.synth.studio import write_studio
from studio.cli import main
from touche.data import Dataset
from touche.data.schema import CLIP_KINDS
from touche.geometry import closest_points_segments


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    out = tmp_path_factory.mktemp("studio")
    info = write_studio(out, minutes=0.3, seed=3)
    return out, info


def test_files_written(studio):
    out, info = studio
    for name in (
        "ground_truth.h5",
        "faults.json",
        "mapping.json",
        "mapping_bvh.json",
        "clean.json",
        "manifest.json",
        "studio.json",
    ):
        assert (out / name).is_file(), name
    manifest = json.loads((out / "manifest.json").read_text())
    assert len(manifest["takes"]) == info["clips"]
    for t in manifest["takes"]:
        assert (out / t["file"]).is_file() and (out / t["file"]).with_suffix(".bvh").is_file()
    with Dataset.open(out / "ground_truth.h5") as ds:
        ds.check()
        assert {c.kind for c in ds.clips()} == set(CLIP_KINDS)
    assert load_mapping(out / "mapping.json").source == "markers"
    assert load_mapping(out / "mapping_bvh.json").source == "bvh"


def test_c3d_holds_the_recorded_faults(studio):
    out, _ = studio
    record = json.loads((out / "faults.json").read_text())
    with Dataset.open(out / "ground_truth.h5") as ds:
        sk = ds.skeleton
        clip = ds.read_clip("defence_000")
    rec = record["takes"]["defence_000"]
    m = read_c3d(out / "takes" / "defence_000.c3d")
    assert m.rate == 100.0 and m.units == "mm" and m.n_markers == len(marker_set())
    assert m.subjects[0] == "Fighter" and "Sword:SWD_TIP" in m.labels
    short = list(m.short_labels)
    expected = np.zeros(m.positions.shape[:2], dtype=bool)
    for lab, s, e in rec["gaps"]:
        expected[s:e, short.index(lab)] = True
    assert np.array_equal(m.missing, expected)  # gaps from the residual word, as recorded
    cleaned_raw, _ = clean(m, {"fill": [], "spikes": False, "swaps": False, "lowpass_hz": None, "target_rate": None})
    truth = truth_in_room(clip, sk, rec["rate"], rec["placement"])
    ok = ~np.isnan(cleaned_raw.positions[..., 0])
    err = np.linalg.norm(cleaned_raw.positions - truth, axis=-1)
    faulty = np.zeros_like(ok)
    for lab, f in rec["spikes"]:
        faulty[f, short.index(lab)] = True
        assert err[f, short.index(lab)] > 0.025
    for a, b, s, e in rec["swaps"]:
        faulty[s:e, [short.index(a), short.index(b)]] = True
    assert np.percentile(err[ok & ~faulty], 99) < 0.0025  # the rest is 0.4 mm noise


def test_mapping_recovers_the_marked_skeleton_exactly():
    sk, clips = generate_clips(0.2, 5)
    mapping = mapping_from_dict(mapping_dict())
    markers = marker_set()
    for c in clips[:3]:
        P = markers_of_clip(c, sk, markers)
        m = Markers(
            positions=P, labels=tuple(x.full_label for x in markers), rate=30.0, units="m", meta={"cleaned": True}
        )
        jp, _, sword, opp = map_markers(m, mapping, skeleton=sk)
        assert np.abs(jp - c.joint_pos).max() < 1e-5
        assert np.abs(sword - c.sword).max() < 1e-5 and np.abs(opp - c.opponent_sword).max() < 1e-5


def test_bvh_is_the_skeleton(studio):
    out, _ = studio
    with Dataset.open(out / "ground_truth.h5") as ds:
        sk = ds.skeleton
        clip = ds.read_clip("attack_000")
    b = read_bvh(out / "takes" / "attack_000.bvh")
    assert b.joints == sk.joints[1:] and b.rate == pytest.approx(30.0)
    gp, _ = b.fk()
    assert np.abs(gp / 100.0 - clip.joint_pos[:, 1:]).max() < 1e-3


def test_import_recovers_the_ground_truth(studio, tmp_path):
    out, _ = studio
    clean_options = json.loads((out / "clean.json").read_text())
    results = import_manifest(out / "manifest.json", tmp_path / "mocap.h5", clean_options=clean_options)
    assert not [r.error for r in results if r.error]
    with Dataset.open(out / "ground_truth.h5") as gt, Dataset.open(tmp_path / "mocap.h5") as got:
        got.check()
        assert {c.kind for c in got.clips()} == set(CLIP_KINDS)
        for c in gt.clips():
            i = got.read_clip(c.name)
            assert i.kind == c.kind and i.direction == c.direction
            n = min(c.n_frames, i.n_frames)
            assert abs(c.n_frames - i.n_frames) <= 1
            err = np.linalg.norm(i.joint_pos[:n] - c.joint_pos[:n], axis=-1)
            assert err.mean() < 0.01, c.name
            if c.kind == "defence":
                tc = np.array(c.attrs["contacts"])
                _, _, d = closest_points_segments(
                    i.sword[tc, 0], i.sword[tc, 1], i.opponent_sword[tc, 0], i.opponent_sword[tc, 1]
                )
                assert np.mean(d < 0.03) >= 0.9


def test_cleaning_finds_injected_spikes_and_swaps():
    sk, clips = generate_clips(0.3, 11)
    clip = max(clips, key=lambda c: c.n_frames)
    markers = marker_set()
    place = {"yaw_rad": 0.7, "offset_m": [0.4, 0.0, -0.9]}
    truth = truth_in_room(clip, sk, 100.0, place)
    cfg = FaultConfig(spikes_per_s=0.6, swaps_per_s=0.3)
    P, rec = inject(truth, markers, 100.0, np.random.default_rng(2), cfg)
    assert len(rec["spikes"]) >= 5 and len(rec["swaps"]) >= 3
    m = Markers(positions=P, labels=tuple(x.full_label for x in markers), rate=100.0, units="m")
    opts = {"up_axis": "Y", "lowpass_hz": None, "target_rate": None}
    cl, rep = clean(m, opts)
    raw, _ = clean(m, {**opts, "fill": [], "spikes": False, "swaps": False})
    s = score_take(truth, raw, cl, rep, rec)
    assert s["spikes_found"] >= 0.9 * s["spikes_injected"] and s["spikes_false"] <= 2
    assert s["swaps_found"] >= 0.9 * s["swaps_injected"]
    assert s["rmse_m"]["rigid"] < 0.003 < s["rmse_linear_m"]["rigid"]
    assert s["rmse_m"]["spline"] < s["rmse_linear_m"]["spline"]


def test_cli_synth_then_info(tmp_path, capsys):
    out = tmp_path / "st"
    assert main(["synth-mocap", "--out", str(out), "--minutes", "0.2", "--seed", "2", "--no-bvh"]) == 0
    assert main(["info", str(out / "mocap.h5")]) == 0
    text = capsys.readouterr().out
    for kind in CLIP_KINDS:
        assert f"{kind} " in text
    with Dataset.open(out / "mocap.h5") as got, Dataset.open(out / "ground_truth.h5") as gt:
        assert got.splits() == gt.splits()
        d = got.read_clip("defence_000")
        assert d.attrs["contacts"] == gt.read_clip("defence_000").attrs["contacts"]
        assert d.cleaning["summary"]["markers"] == 72
    assert main(["synth-mocap", "--out", str(out), "--minutes", "0.2"]) == 2
    assert "is not empty" in capsys.readouterr().err
