"""The fight loop's mechanics with random models: placement, approach, events, determinism."""

from __future__ import annotations

import json

import numpy as np
import pytest

from collector.virtual_player import VirtualPlayer
from tests.play.helpers import library, random_network, random_recognizer
from touche import ToucheError
from touche.runtime.fight import Fight, FightConfig
from touche.runtime.planner import APPROACH, DEFEND, PlannerError, PlannerParams


def player_poses(seconds: float, seed: int = 0, strikes: int = 0) -> np.ndarray:
    vp = VirtualPlayer(seed=seed)
    for k in range(strikes):
        vp.prompt(1 + k % 8, 4.0 + 1.6 * k)
    return vp.evaluate(np.arange(int(seconds * 90)) / 90)[0]


def fight(seed: int = 0, animation: str = "network", **params) -> Fight:
    lib = library()
    net = random_network(lib.skeleton.n_joints) if animation == "network" else None
    return Fight(random_recognizer(), lib, net, PlannerParams(**params), FightConfig(animation=animation), seed)


def run(f: Fight, poses: np.ndarray):
    return [f.step(p[0], p[1], p[2]) for p in poses]


def test_each_frame_gives_pose_recognition_state_and_events_all_json_ready():
    f = fight(attack_rate=1.0, p_counter=0.5, p_abort=0.5)
    results = run(f, player_poses(12, strikes=4))
    r = results[-1]
    assert r.pose.joint_pos.shape == (24, 3) and r.pose.sword.shape == (2, 3)
    assert r.state in ("approach", "defend", "attack")
    assert 0 <= r.recognition.label <= 8 and 0.0 <= r.recognition.progress <= 1.0
    json.dumps([x.to_dict() for x in results[::30]])
    json.dumps(f.state_dict())
    events = [e for x in results for e in x.events]
    assert all({"type", "t", "frame"} <= set(e) for e in events)
    assert [x.frame for x in results] == list(range(len(results)))
    assert [e["frame"] for e in events] == sorted(e["frame"] for e in events)


def test_the_character_walks_in_stops_when_close_and_faces_the_player():
    f = fight(attack_rate=0.0, close_distance=1.7)
    poses = player_poses(8)
    results = run(f, poses)
    head = poses[:, 0, :3]
    roots = np.array([r.character_world()[0][0] for r in results])
    dist = np.hypot(*(roots - head)[:, [0, 2]].T)
    arrived = next(i for i, r in enumerate(results) if r.state == DEFEND)
    assert results[0].state == APPROACH and results[0].motion == "walk"
    assert dist[0] > 2.5 and dist[arrived] <= 1.7 + 0.02
    assert np.all(np.diff(dist[:arrived]) < 0.02)  # walking towards the player
    steps = np.linalg.norm(np.diff(roots, axis=0), axis=1)
    assert steps.max() < 0.05  # the re-basing onto the root moved nothing in the world
    assert np.allclose(roots[:, 1], 0.0)  # on the floor
    # after arriving, the character's +Z points at the player
    place = results[-1].placement
    to_player = place.to_character(head[-1])
    assert to_player[2] > 1.5 and abs(to_player[0]) < 0.3


def test_the_same_seed_gives_the_same_fight():
    poses = player_poses(10, strikes=4)
    a = run(fight(seed=3, attack_rate=2.0, p_counter=1.0, p_abort=1.0), poses)
    b = run(fight(seed=3, attack_rate=2.0, p_counter=1.0, p_abort=1.0), poses)
    c = run(fight(seed=4, attack_rate=2.0, p_counter=1.0, p_abort=1.0), poses)
    assert [x.events for x in a] == [x.events for x in b]
    np.testing.assert_array_equal(a[-1].pose.joint_pos, b[-1].pose.joint_pos)
    assert [x.events for x in a] != [x.events for x in c]


def test_parameters_change_between_frames_and_bad_ones_are_refused():
    f = fight(attack_rate=0.0)
    poses = player_poses(6)
    run(f, poses[:300])
    with pytest.raises(PlannerError):
        f.set_params(p_abort=2.0)
    assert f.params.p_abort == 0.5
    f.set_params(attack_rate=40.0, p_abort=0.0)
    results = run(f, poses[300:])
    events = [e for r in results for e in r.events]
    assert events[0]["type"] == "params" and events[0]["attack_rate"] == 40.0
    assert any(e["type"] == "attack" and e["reason"] == "timer" for e in events)


def test_condition_c_plays_clips_only():
    f = fight(animation="clips", attack_rate=0.0)
    assert f.network is None and f.animator is None
    results = run(f, player_poses(16, strikes=6))
    motions = {r.motion for r in results}
    assert "block" in motions and "idle" in motions and "network" not in motions
    with pytest.raises(ToucheError, match="needs a defence model"):
        Fight(random_recognizer(), library(), None, PlannerParams(), FightConfig(animation="network"))


def test_fight_config_is_checked():
    with pytest.raises(ToucheError, match="animation"):
        FightConfig(animation="puppets")
    with pytest.raises(ToucheError, match="unknown fight setting 'fade'"):
        FightConfig.from_dict({"fade": 0.1})
    assert FightConfig.from_dict({"collision": {"reach_m": 0.2}}).collision.reach_m == 0.2
