"""The Play page's model (Qt-free): a live fight in its worker at 90 Hz, live parameters, pause,
the recording, replay; the preset picker's logic; the refusals."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from play.live import FRAMES, frame_row
from play.presets import load_preset
from play.replay import FightReplay
from play.session import PlaySession, ViewFrame, next_free
from play.stats import fight_stats
from tests.play.helpers import library, random_network, random_recognizer
from touche import ToucheError
from touche.live import SharedRing, new_ring_path
from touche.runtime.fight import Fight
from touche.runtime.planner import PlannerError


def poll_until(session: PlaySession, cond, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, f"timed out in mode {session.mode}: {session.error}"
        session.poll()
        time.sleep(1 / 30)


@pytest.fixture(scope="module")
def live_fight(smoke_run_folder, tmp_path_factory):
    """One live fight against the sparring player: parameters moved and paused on the way,
    recorded; returns the session after Stop and what was seen while it ran."""
    out = tmp_path_factory.mktemp("live") / "fight.h5"
    s = PlaySession()
    s.set_run(smoke_run_folder["run"])
    s.record_path = out
    seen = {"frames": [], "paused_t": []}
    s.subscribe(lambda sess, changed: seen["frames"].append(sess.frame.frame) if "frame" in changed else None)
    s.start()
    assert s.recording and s.running
    poll_until(s, lambda: s.frame is not None and s.frame.t > 2.0)
    s.set_param("attack_rate", 1.25)
    s.set_param("p_abort", 0.4)
    poll_until(s, lambda: any(e["type"] == "params" for e in s.events))
    s.pause()
    poll_until(s, lambda: s.mode == "paused")
    t = s.frame.t
    time.sleep(0.4)
    s.poll()
    seen["paused_t"] = [t, s.frame.t]
    s.resume()
    poll_until(s, lambda: s.mode == "running" and s.frame.t > t + 1.0)
    s.stop()
    return s, out, seen


def test_a_live_fight_streams_its_frames_at_90_hz_and_takes_the_parameters_live(live_fight, smoke_run_folder):
    s, _, seen = live_fight
    assert s.mocap == smoke_run_folder["mocap"]  # found from the run's run.json
    assert s.mode == "finished" and not s.running and s.result["frames"] > 3 * 90
    f = s.frame
    assert f.joints.shape == (24, 3) and f.sword.shape == (2, 3) and f.blade.shape == (2, 3)
    assert np.all(np.isfinite(f.joints)) and f.joints[:, 1].min() > -0.05  # on the floor, in the world
    assert f.state in ("approach", "defend", "attack") and f.motion in ("network", "attack", "walk", "idle", "block")
    assert len(set(seen["frames"])) > 30 and seen["frames"] == sorted(seen["frames"])  # the view saw it move
    (params,) = [e for e in s.events if e["type"] == "params"]  # both changes went in one message
    assert params["attack_rate"] == 1.25 and params["p_abort"] == 0.4 and params["p_counter"] == 0.9
    assert seen["paused_t"][0] == seen["paused_t"][1]  # the clock stopped while paused
    assert s.events[0]["type"] == "start" and s.events[-1]["type"] == "end" and s.events[-1]["reason"] == "stopped"
    assert s.events[0]["preset"]["name"] == "D" and s.events[0]["params"]["attack_rate"] == 0.3


def test_the_recorded_fight_holds_every_event_and_replays_frame_by_frame(live_fight):
    s, out, _ = live_fight
    assert s.result["record"] == str(out) and out.is_file()
    assert s.result["log"] == str(out.with_suffix(".events.jsonl"))
    assert s.record_path == out.with_name("fight-2.h5")  # the next Start records into a new file
    logged = [json.loads(line) for line in Path(s.result["log"]).read_text().splitlines()]
    assert logged == s.events  # the log beside the recording, line by line as the events happened
    replay = FightReplay.open(out)
    assert replay.recording.events == s.events and replay.n_frames == s.result["frames"]
    assert fight_stats(replay.recording.events) == s.stats() == s.result["stats"]
    s.open_fight(out)
    assert s.mode == "replay" and s.parents == list(replay.recording.skeleton.parents)
    i = replay.n_frames // 2
    s.seek(i)
    f = replay.frame(i)
    assert s.frame.frame == i and s.frame.state == f["state"] and s.frame.label == f["class"]
    assert np.allclose(s.frame.joints, f["character"]["joint_pos"]) and np.allclose(s.frame.blade, f["player_blade"])
    assert s.stats() == fight_stats(replay.events_until(i))
    assert all(e["t"] <= s.frame.t + 1e-9 for e in s.hud_events())
    assert s.advance(0.5) and abs(s.frame.t - (f["t"] + 0.5)) < 0.02
    s.seek(10**9)
    assert s.position == replay.n_frames - 1 and not s.advance(0.1)


def test_the_next_recording_goes_into_a_free_file(tmp_path):
    assert next_free(tmp_path / "fight.h5") == tmp_path / "fight.h5"
    (tmp_path / "fight.h5").write_bytes(b"x")
    (tmp_path / "fight-2.events.jsonl").write_text("")  # a log alone also takes its name
    assert next_free(tmp_path / "fight.h5") == tmp_path / "fight-3.h5"
    assert next_free(tmp_path / "fight-3.h5") == tmp_path / "fight-3.h5"
    (tmp_path / "fight-3.h5").write_bytes(b"x")
    assert next_free(tmp_path / "fight-3.h5") == tmp_path / "fight-4.h5"


def test_a_ring_row_gives_back_the_frame_the_fight_made():
    lib = library()
    preset = load_preset("D")
    fight = Fight(random_recognizer(), lib, random_network(lib.skeleton.n_joints), preset.planner, preset.fight_config())
    head = np.array([0.0, 1.6, 0.0, 0.0, 0.0, 0.0, 1.0])
    hand = np.array([0.25, 1.2, -0.3, 0.0, 0.0, 0.0, 1.0])
    ring = SharedRing(new_ring_path("test-play"), FRAMES, 8, create=True)
    try:
        for _ in range(4):
            r = fight.step(head, hand, hand)
            ring.write(r.frame, frame_row(r, np.stack([head, hand, hand]), np.ones(3)))
        f = ViewFrame.from_row(ring.latest(1))
    finally:
        ring.unlink()
    joints, sword = r.character_world()
    assert f.frame == 3 and f.t == r.t and f.state == r.state and f.motion == r.motion
    assert np.allclose(f.joints, joints) and np.allclose(f.sword, sword) and np.allclose(f.blade, r.player_blade)
    assert f.label == r.recognition.label and f.tracked == (True, True, True) and np.allclose(f.head, head)


def test_presets_are_chosen_edited_saved_and_loaded(tmp_path):
    s = PlaySession()
    changes = []
    s.subscribe(lambda _s, changed: changes.append(changed))
    s.choose_preset("A")
    assert s.params == load_preset("A").planner and not s.edited and {"params"} in changes
    s.set_param("p_counter", 0.35)
    assert s.edited and s.params.p_counter == 0.35 and s.spec()["preset"] == "A"  # A's animation, edited values
    assert s.spec()["params"]["p_counter"] == 0.35
    with pytest.raises(PlannerError, match="p_abort"):
        s.set_param("p_abort", 1.5)
    saved = s.save_preset(tmp_path / "mine.json")
    again = load_preset(saved)
    assert again.name == "mine" and again.planner == s.params and again.animation == "network"
    assert not s.edited and s.preset_source == str(saved) and s.spec()["preset"] == str(saved)
    s.choose_preset("C")
    assert s.preset.animation == "clips" and s.params.attack_rate == 0.5
    s.choose_preset(saved)
    assert s.params.p_counter == 0.35
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "touche-fight-preset", "version": 1, "planner": {"attack_rat": 1}}))
    with pytest.raises(ToucheError, match="attack_rat"):
        s.choose_preset(bad)
    with pytest.raises(ToucheError, match="built-in"):
        s.save_preset(Path(load_preset.__globals__["PRESET_DIR"]) / "D.json")


def test_a_fight_that_cannot_start_says_why_in_one_line(smoke_run_folder, tmp_path):
    s = PlaySession()
    with pytest.raises(ToucheError, match="choose a run folder"):
        s.start()
    with pytest.raises(ToucheError, match="holds no gesture bundle"):
        s.set_run(tmp_path)
    s.set_run(smoke_run_folder["run"])
    taken = tmp_path / "taken.h5"
    taken.write_bytes(b"mine")
    s.record_path = taken
    with pytest.raises(ToucheError, match="already exists"):
        s.start()
    s.record_path = smoke_run_folder["mocap"]
    with pytest.raises(ToucheError, match="already exists"):  # an input is never written over
        s.start()
    s.record_path = None
    s.set_models(defence_run="")
    assert "defence model" in s.models_problem()
    s.choose_preset("C")  # the control condition needs no defence model
    assert s.models_problem() == ""
    with pytest.raises(ToucheError, match="--player"):
        s.set_player("udp:notaport")
    assert not s.running and s.mode == "idle"


def test_a_fight_whose_models_fail_to_load_reports_the_worker_error(smoke_run_folder, tmp_path):
    s = PlaySession()
    s.set_run(smoke_run_folder["run"])
    bad = tmp_path / "mocap.h5"
    bad.write_bytes(b"not hdf5" * 100)
    s.set_models(mocap=bad)
    s.start()
    poll_until(s, lambda: s.mode == "error", timeout=60)
    assert str(bad) in s.error and "\n" not in s.error
    s.close()
