"""``make demo``'s real-motion step: the CMU swordplay when the third-party data are there."""

from __future__ import annotations

import json

from studio.demo import CHECKED_STRIKES, real_motion_steps, summarise_real


def test_without_the_third_party_data_the_step_is_skipped(tmp_path):
    assert real_motion_steps(tmp_path / "out", tmp_path / "no-shared-data") == []
    assert "not evaluated" in summarise_real(tmp_path / "out")["skipped"]


def test_with_the_data_it_converts_with_the_checked_strikes_and_evaluates(shared_data, tmp_path):
    plan = real_motion_steps(tmp_path, shared_data)
    commands = [cmd for _, cmd in plan]
    assert [c[0] for c in commands] == ["mocap-to-stream"] * 3 + ["evaluate"] * 3
    assert "--segments" in commands[0] and str(CHECKED_STRIKES) in commands[0] and CHECKED_STRIKES.is_file()
    assert commands[1][-4:] == ["--bounds", "button", "--out", str(tmp_path / "real" / "cmu_swordplay_button.h5")]
    assert commands[3][2] == str(tmp_path / "runs" / "all" / "gesture") and commands[3][3] == str(tmp_path / "real" / "cmu_swordplay.h5")
    assert commands[4][3] == str(tmp_path / "real" / "cmu_swordplay_button.h5")


def test_the_summary_reads_the_real_reports(tmp_path):
    events = {"segments": 16, "before_half": 9, "recall_before_half": 0.5625, "f1": 0.7, "precision": 0.8, "recall": 0.6,
              "median_latency_ms": 120.0, "false_per_minute": 0.5}
    (tmp_path / "real_swordplay_report.json").write_text(json.dumps({"none_kept": 0.95, "mid_accuracy": 0.6, "events": events}))
    (tmp_path / "real_punches_report.json").write_text(json.dumps({"none_kept": 0.99, "events": {"false_per_minute": 0.1}}))
    s = summarise_real(tmp_path)
    assert "swordplay_button_bounds" not in s  # not evaluated
    assert s["swordplay"]["begins_before_half"] == 9 and s["swordplay"]["strikes"] == 16 and s["swordplay"]["none_kept"] == 0.95
    assert s["punches"] == {"none_kept": 0.99, "false_per_minute": 0.1}
    (tmp_path / "real_swordplay_button_report.json").write_text(json.dumps({"none_kept": 0.97, "events": events}))
    assert summarise_real(tmp_path)["swordplay_button_bounds"]["none_kept"] == 0.97
