"""The Play model: built from a JSON spec, stepped, subscribed to, its log and recording."""

from __future__ import annotations

import json

import numpy as np
import pytest

from play.model import Play, PlaySpec
from play.replay import FightReplay
from play.stats import fight_stats
from touche import ToucheError


def spec(runs, tmp_path, **kw) -> dict:
    d = PlaySpec(gesture_run=str(runs["gesture"]), defence_run=str(runs["defence"]), mocap=str(runs["mocap"]),
                 seconds=6.0, log=str(tmp_path / "events.jsonl"), **kw).to_dict()
    return json.loads(json.dumps(d))  # what a worker process receives


def test_a_play_from_a_json_spec_steps_and_tells_its_subscribers(smoke_runs, tmp_path):
    play = Play.from_spec(spec(smoke_runs, tmp_path, preset="A", record=True))
    seen: dict[str, int] = {}
    unsubscribe = play.subscribe(lambda kind, payload: seen.__setitem__(kind, seen.get(kind, 0) + 1))
    frames = [play.step() for _ in range(90)]
    assert [r.frame for r in frames] == list(range(90)) and seen["frame"] == 90
    json.dumps(frames[-1].to_dict())
    play.set_params(attack_rate=3.0)  # between frames
    play.pause()
    assert play.step() is None and not play.finished and play.frame == 90
    play.resume()
    stats = play.run()
    assert play.step() is None and play.finished
    assert seen["end"] == 1 and seen["event"] == len(play.events) - 1  # all but the start, sent before subscribing
    unsubscribe()
    assert stats == fight_stats(play.events) and stats["frames"] == 6 * 90
    params = [e for e in play.events if e["type"] == "params"]
    assert len(params) == 1 and params[0]["attack_rate"] == 3.0 and params[0]["frame"] == 90
    lines = [json.loads(line) for line in (tmp_path / "events.jsonl").read_text().splitlines()]
    assert lines == play.events


def test_the_log_holds_every_event_as_it_happens(smoke_runs, tmp_path):
    """A run that is killed leaves a log of complete lines up to that moment."""
    play = Play.from_spec(spec(smoke_runs, tmp_path, preset="D"))
    for _ in range(200):
        play.step()
    lines = (tmp_path / "events.jsonl").read_text().splitlines()
    assert [json.loads(line) for line in lines] == play.events  # flushed line by line, no close needed
    play.finish("stopped")
    assert play.events[-1]["type"] == "end" and play.events[-1]["reason"] == "stopped"


def test_a_recorded_fight_replays_frame_by_frame(smoke_runs, tmp_path):
    play = Play.from_spec(spec(smoke_runs, tmp_path, preset="D", record=True))
    results = []
    play.subscribe(lambda kind, r: results.append(r) if kind == "frame" else None)
    play.run()
    path = play.save_recording(tmp_path / "fight.h5")
    replay = FightReplay.open(path)
    assert replay.n_frames == len(results) == 540
    for i in (0, 100, 539):
        f = replay.frame(i)
        live = results[i].to_dict()
        assert f["state"] == live["state"] and f["class"] == live["class"]
        np.testing.assert_allclose(f["character"]["joint_pos"], live["character"]["joint_pos"], atol=1e-4)
        np.testing.assert_allclose(f["player_blade"], live["player_blade"], atol=1e-4)
        assert f["events"] == [e for e in play.events if e["frame"] == i]
    seen = []
    replay.subscribe(lambda kind, f: seen.append(f["frame"]))
    replay.seek(10_000)
    assert seen == [539] and replay.index_at(2.0) == 180
    assert replay.stats == play.stats
    assert replay.events_until(539) == [e for e in play.events if e["frame"] <= 539]
    assert play.events[-1]["frame"] == 540  # the end comes after the last frame


def test_bad_specs_are_refused_with_the_setting_named(smoke_runs, tmp_path):
    with pytest.raises(ToucheError, match="unknown play setting 'speed'"):
        Play.from_spec({**spec(smoke_runs, tmp_path), "speed": 2})
    with pytest.raises(ToucheError, match="unknown sparring option 'rate'"):
        Play.from_spec(spec(smoke_runs, tmp_path, sparring={"rate": 1.0}))
    with pytest.raises(ToucheError, match="p_abort"):
        Play.from_spec(spec(smoke_runs, tmp_path, params={"p_abort": -1}))
