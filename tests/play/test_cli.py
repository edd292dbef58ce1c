"""``touche play``: headless fights, replays, outputs, one-line errors (smoke-trained models)."""

from __future__ import annotations

import json
import shutil

import cv2
import pytest

from play.presets import load_preset, save_preset
from play.stats import fight_stats, without_timing
from tests.play.conftest import touche, touche_error
from touche.data.fight import read_fight


def models(runs) -> list[str]:
    return ["--gesture-run", str(runs["gesture"]), "--defence-run", str(runs["defence"]), "--mocap", str(runs["mocap"])]


def read_log(path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_a_headless_fight_writes_stats_that_agree_with_its_log(smoke_runs, tmp_path):
    out = tmp_path / "a"
    out.mkdir()
    r = touche("play", *models(smoke_runs), "--player", "simulated", "--preset", "D", "--seconds", "12", "--seed", "0",
               "--log", out / "events.jsonl", "--stats", out / "stats.json", "--record", out / "fight.h5")
    assert "strikes" in r.stdout and "fight recorded" in r.stdout
    stats = json.loads((out / "stats.json").read_text())
    events = read_log(out / "events.jsonl")
    assert events[0]["type"] == "start" and events[-1]["type"] == "end"
    assert events[0]["preset"]["name"] == "D" and events[0]["params"]["attack_rate"] == 0.3
    assert stats == fight_stats(events)
    for key in ("player_strikes", "blocked", "block_rate", "player_hits", "character_hits", "attacks", "counters",
                "aborts", "attack_rate_measured", "counter_same_direction", "mean_reaction_s", "seconds_per_state",
                "frames", "wall_s", "realtime_factor"):
        assert key in stats
    assert stats["frames"] == 12 * 90
    assert sum(stats["seconds_per_state"].values()) == pytest.approx(12.0, abs=0.02)
    rec = read_fight(out / "fight.h5")
    assert rec.n_frames == 12 * 90 and rec.events == events and rec.preset["name"] == "D"
    assert set(rec.models) == {"gesture", "defence", "mocap"} and len(rec.models["defence"]["sha256"]) == 64

    # the same seed: the same stats; the recorded fight plays back to the same stats and a video
    out2 = tmp_path / "b"
    touche("play", *models(smoke_runs), "--preset", "D", "--seconds", "12", "--seed", "0", "--stats", out2 / "stats.json",
           "--quiet")
    assert without_timing(json.loads((out2 / "stats.json").read_text())) == without_timing(stats)
    touche("play", "--replay", out / "fight.h5", "--stats", out / "replayed.json", "--log", out / "replayed.jsonl",
           "--video", out / "fight.mp4", "--view", "side")
    assert json.loads((out / "replayed.json").read_text()) == stats
    assert read_log(out / "replayed.jsonl") == events
    cap = cv2.VideoCapture(str(out / "fight.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 12 * 30
    cap.release()
    # touche info knows the kind: the length, the preset, the stored stats, the events by type
    info = json.loads(touche("info", out / "fight.h5", "--json").stdout)
    assert info["kind"] == "fight" and info["frames"] == 12 * 90 and info["preset"] == "D" and info["seed"] == 0
    assert info["stats"]["blocked"] == stats["blocked"] and sum(info["events"].values()) == len(events)
    assert "kind      fight" in touche("info", out / "fight.h5").stdout


def test_run_folders_holding_both_bundles(smoke_runs, tmp_path):
    flat, nested = tmp_path / "flat", tmp_path / "nested"
    for name in ("gesture", "defence"):
        shutil.copytree(smoke_runs[name], nested / name)
        for f in smoke_runs[name].glob(f"{name}.*"):
            flat.mkdir(exist_ok=True)
            shutil.copy(f, flat / f.name)
    for run in (flat, nested):
        touche("play", "--run", run, "--mocap", smoke_runs["mocap"], "--seconds", "2", "--stats", tmp_path / f"{run.name}.json", "--quiet")
    a, b = (json.loads((tmp_path / f"{n}.json").read_text()) for n in ("flat", "nested"))
    assert without_timing(a) == without_timing(b)
    assert "holds no defence bundle" in touche_error("play", "--run", smoke_runs["gesture"], "--mocap", smoke_runs["mocap"])


def test_a_recorded_stream_as_the_player_and_a_preset_file_with_overrides(smoke_runs, tmp_path):
    custom = tmp_path / "mine.json"
    save_preset(load_preset("C").with_params(attack_rate=2.0), custom)
    touche("play", *models(smoke_runs), "--player", f"replay:{smoke_runs['strikes']}", "--preset", custom,
           "--p-abort", "0.25", "--seconds", "80", "--log", tmp_path / "e.jsonl", "--stats", tmp_path / "s.json", "--quiet")
    events = read_log(tmp_path / "e.jsonl")
    start = events[0]
    assert start["preset"]["animation"] == "clips" and start["params"]["attack_rate"] == 2.0 and start["params"]["p_abort"] == 0.25
    assert events[-1]["reason"] == "source finished"  # the recorded stream (47.5 s) is shorter
    stats = json.loads((tmp_path / "s.json").read_text())
    assert stats["player_swings"] > 5 and stats["attacks"] > 5


def test_user_errors_are_one_line_and_outputs_never_overwrite_inputs(smoke_runs, tmp_path):
    m = models(smoke_runs)
    assert "--mocap" in touche_error("play", "--gesture-run", smoke_runs["gesture"], "--defence-run", smoke_runs["defence"])
    assert "no such preset" in touche_error("play", *m, "--preset", "Z")
    assert "--player 'hdmi'" in touche_error("play", *m, "--player", "hdmi")
    assert "one of the inputs" in touche_error("play", *m, "--log", smoke_runs["mocap"])
    assert "one of the inputs" in touche_error("play", *m, "--stats", smoke_runs["defence"] / "defence.json")
    assert "p_counter" in touche_error("play", *m, "--p-counter", "1.5")
    existing = tmp_path / "fight.h5"
    existing.write_bytes(b"mine")
    assert "already exists" in touche_error("play", *m, "--record", existing)
    assert existing.read_bytes() == b"mine"
    assert "not an HDF5 file" in touche_error("play", "--replay", existing)
    assert "is a 'mocap' file" in touche_error("play", "--replay", smoke_runs["mocap"])
    assert "no such run folder" in touche_error("play", "--run", tmp_path / "nothing", "--mocap", smoke_runs["mocap"])
