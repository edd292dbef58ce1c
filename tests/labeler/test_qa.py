"""QA: planted problems are flagged, clean streams give none; the CLI writes qa.json."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from labeler.edits import EditSession
from labeler.qa import REASONS, run_qa
from studio.cli import main
from tests.labeler.synth import gesture_stream, mocap_file, planted_stream, write_gestures


def test_planted_problems_are_flagged_and_the_clean_stream_is_not(tmp_path: Path) -> None:
    planted, where = planted_stream()
    path = tmp_path / "g.h5"
    write_gestures(path, [planted, gesture_stream("clean", seed=3)])
    r = run_qa(path)
    found = {(e["stream"], e["details"].get("segment")): e["reasons"] for e in r["suspicious"]}
    assert found == {("planted", i): [reason] for reason, i in where.items()}
    mis = next(e for e in r["suspicious"] if "direction_mismatch" in e["reasons"])
    assert mis["label"] == "right" and mis["details"]["motion_class"] == "left"
    assert r["tracking_loss"]["clean"] == 0.0
    assert r["tracking_loss"]["planted"] == pytest.approx(25 / planted.n_frames, abs=1e-6)
    assert r["class_counts"]["right"] == 3 and r["class_counts"]["up_right"] == 2
    d = r["durations"]["up_right"]
    assert d["min"] == pytest.approx(4 / 90, abs=1e-4) and d["max"] == pytest.approx(72 / 90, abs=1e-4)
    assert set(r["reasons"]) == set(REASONS)


def _clean_player_stream(name: str, seed: int, handedness: str = "right", **device_kw):
    from collector.sample import generate_stream
    from collector.session import SessionConfig
    from collector.virtual_player import PlayerStyle

    style = PlayerStyle(p_wrong_direction=0, p_hesitation=0, p_fumble=0, p_hold_too_long=0)
    return generate_stream(name, subject=f"v{seed}", height_m=1.6 + 0.1 * seed, handedness=handedness, reps=2,
                           seed=seed, config=SessionConfig(reps=2, seed=seed), style=style, **device_kw)


def test_virtual_player_clean_streams_have_no_problems_and_planted_ones_are_found(tmp_path: Path) -> None:
    clean = [_clean_player_stream("right_hand", 1), _clean_player_stream("left_hand", 2, "left")]
    path = tmp_path / "vp.h5"
    write_gestures(path, clean)
    r = run_qa(path)
    assert r["suspicious"] == [], r["suspicious"][:3]
    assert sum(r["class_counts"].values()) == 2 * 16
    # plant problems in a copy: a mislabelled direction, a too-short press and a dropout
    with EditSession(path) as s:
        seg = s.segments("right_hand")
        opposite = {1: 5, 2: 6, 3: 7, 4: 8, 5: 1, 6: 2, 7: 3, 8: 4}[int(seg["label"][2])]
        s.set_class("right_hand", 2, opposite)
        a = int(seg["start"][5])
        s.move_boundary("right_hand", 5, "stop", a + 5)
        s.save()
    r = run_qa(path)
    reasons = {e["details"]["segment"]: e["reasons"] for e in r["suspicious"]}
    # the prompt still names the class performed; the cut press (its first 5 frames) lies in the
    # turn from the wind-up, where the blade still moves the wind-up's way
    assert reasons == {2: ["prompt_mismatch", "direction_mismatch"], 5: ["too_short", "direction_mismatch"]}


def test_virtual_player_dropout_is_tracking_lost(tmp_path: Path) -> None:
    stream = _clean_player_stream("drop", 1, tracking_loss=((20.0, 20.5, 2),))
    path = tmp_path / "d.h5"
    write_gestures(path, [stream])
    r = run_qa(path)
    assert r["tracking_loss"]["drop"] == pytest.approx(np.mean(~stream.tracked.all(axis=1)), abs=1e-5)
    assert r["tracking_loss"]["drop"] > 0
    assert r["tracking_loss_by_device"]["drop"]["right"] > 0
    assert r["suspicious"] and all(e["reasons"][0] == "tracking_lost" for e in r["suspicious"])
    # the recorder flagged the take it saw the loss in; QA reports that flag too, nothing else
    assert all(e["details"].get("flags", ["TRACKING_LOST"]) == ["TRACKING_LOST"] for e in r["suspicious"])
    assert {r for e in r["suspicious"] for r in e["reasons"]} <= {"tracking_lost", "flagged"}


def test_mocap_report_summarises_cleaning(tmp_path: Path) -> None:
    path = tmp_path / "m.h5"
    mocap_file(path)
    r = run_qa(path)
    assert r["kind"] == "mocap"
    assert r["cleaning"]["totals"] == {"gaps": 5, "missing_before": 57, "filled_spline": 45, "missing_after": 12,
                                       "gaps_left": 1}
    assert r["summary"]["clips_still_missing"] == 1 and r["summary"]["total_filled_spline"] == 45
    assert [(e["stream"], e["reasons"]) for e in r["suspicious"]] == [("clip1", ["still_missing"])]
    assert r["suspicious"][0]["details"] == {"still_missing": 12, "markers": ["LWRA"]}


def test_cli_writes_the_report(tmp_path: Path, capsys) -> None:
    planted, _ = planted_stream()
    path = tmp_path / "g.h5"
    write_gestures(path, [planted])
    assert main(["qa", str(path), "--out", str(tmp_path / "qa.json")]) == 0
    report = json.loads((tmp_path / "qa.json").read_text())
    assert {"class_counts", "durations", "tracking_loss", "suspicious", "summary"} <= set(report)
    assert "3 suspicious" in capsys.readouterr().out


def test_cli_bad_input_is_one_line(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "x.h5"
    bad.write_bytes(b"not hdf5")
    assert main(["qa", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "x.h5" in err and "not an HDF5 file" in err
    planted, _ = planted_stream()
    path = tmp_path / "g.h5"
    write_gestures(path, [planted])
    assert main(["qa", str(path), "--model", str(tmp_path / "no_run")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "no_run" in err


def _constant_bundle(run: Path, cls: int) -> None:
    """A recogniser bundle that always predicts ``cls`` (zero convolutions, a biased head)."""
    from touche.data import CLASSES
    from touche.features.gesture import N_FEATURES, FeatureNormalizer, FeatureSpec
    from touche.runtime.bundle import save_model

    c = 4
    t = {}
    for i, c_in in enumerate((N_FEATURES, c)):
        t[f"convs.{i}.weight"] = np.zeros((c, c_in, 4), np.float32)
        t[f"convs.{i}.bias"] = np.zeros(c, np.float32)
    t["class_head.weight"] = np.zeros((len(CLASSES), c), np.float32)
    t["class_head.bias"] = np.where(np.arange(len(CLASSES)) == cls, 8.0, 0.0).astype(np.float32)
    t["progress_head.weight"] = np.zeros((1, c), np.float32)
    t["progress_head.bias"] = np.zeros(1, np.float32)
    norm = FeatureNormalizer(np.zeros(N_FEATURES), np.ones(N_FEATURES))
    save_model(run, "gesture", t, {"model": "gesture-conv1d", "classes": list(CLASSES),
                                   "architecture": {"dilations": [4, 1], "channels": c, "kernel_size": 4},
                                   "features": FeatureSpec().to_dict(), "normalization": norm.to_dict(),
                                   "events": {"hold_frames": 1}, "config": {}})


def test_model_disagrees_with_a_recogniser_bundle(tmp_path: Path) -> None:
    path = tmp_path / "g.h5"
    stream = gesture_stream("s", plan=[(3, 70), (1, 70), (3, 70), (5, 70)])
    write_gestures(path, [stream])
    run = tmp_path / "run"
    _constant_bundle(run, 3)  # always "right"
    r = run_qa(path, model=run)
    found = {e["details"]["segment"]: e for e in r["suspicious"]}
    assert sorted(found) == [1, 3]
    assert all(e["reasons"] == ["model_disagrees"] and e["details"]["model_label"] == "right" for e in found.values())
    assert r["model"] == str(run)
    assert main(["qa", str(path), "--model", str(run), "--out", str(tmp_path / "qa.json")]) == 0


def test_label_command_rejects_a_bad_file_in_one_line(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "broken.h5"
    bad.write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 20)  # the signature, then nothing
    assert main(["label", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "broken.h5" in err


def test_qa_of_unsaved_edits_matches_the_file_and_follows_the_edits(tmp_path: Path) -> None:
    from labeler.qa import run_qa_session

    planted, where = planted_stream()
    path = tmp_path / "g.h5"
    write_gestures(path, [planted, gesture_stream("clean", seed=3)])
    on_file = run_qa(path)
    with EditSession(path) as s:
        live = run_qa_session(s)
        assert live.pop("unsaved_edits") is False
        assert json.dumps(live, sort_keys=True) == json.dumps(on_file, sort_keys=True)
        s.set_class("clean", 0, "down")  # "up" relabelled as its opposite, not saved
        s.trim("planted", 0, int(planted.segments["start"][3]))  # cuts the short press and the dropout away
        live = run_qa_session(s)
    assert live["unsaved_edits"] is True
    found = {(e["stream"], e["details"].get("segment")): e["reasons"] for e in live["suspicious"]}
    assert found == {("planted", where["direction_mismatch"]): ["direction_mismatch"],
                     ("clean", 0): ["prompt_mismatch", "direction_mismatch"]}
