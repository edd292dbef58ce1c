"""The behaviour planner (Figure 2) driven by a scripted player, seeds fixed."""

from __future__ import annotations

import numpy as np
import pytest

from touche.runtime.planner import ABORTS, APPROACH, ATTACK, DEFEND, BehaviourPlanner, PlannerError, PlannerParams

HZ = 90.0
ATTACK_S = 1.0  # how long the scripted animation takes to finish an attack


def drive(params: PlannerParams, seconds: float, *, seed: int = 0, strike_every: float | None = None,
          strike_s: float = 0.3, hit_when=None) -> tuple[BehaviourPlanner, list[dict], int]:
    """Run the planner with a player striking every ``strike_every`` s (begin, then a complete
    end ``strike_s`` later, a random class each time) and attacks lasting ``ATTACK_S``.
    Returns the planner, its events and how many strikes ended while it defended."""
    rng = np.random.default_rng(seed + 100)
    planner = BehaviourPlanner(params, np.random.default_rng(seed))
    events: list[dict] = []
    ends_in_defend = 0
    next_strike, strike_end, label = (strike_every or np.inf), np.inf, 0
    for i in range(int(seconds * HZ)):
        t = i / HZ
        begun, ended = [], []
        if t >= next_strike:
            label = int(rng.integers(1, 9))
            begun, strike_end, next_strike = [label], t + strike_s, t + strike_every
        if t >= strike_end:
            ended, strike_end = [label], np.inf
            ends_in_defend += planner.state == DEFEND
        attack_t = planner.attack["t"] if planner.attack else None
        finished = attack_t is not None and t - attack_t >= ATTACK_S
        hit = bool(hit_when and planner.state == ATTACK and hit_when(t, attack_t))
        events += planner.update(t, distance=0.5, strikes_begun=begun, strikes_ended=ended,
                                 hit_by_player=hit, attack_finished=finished)
    return planner, events, ends_in_defend


def defend_seconds(events: list[dict], t_end: float) -> float:
    total, since, state = 0.0, 0.0, APPROACH
    for e in events:
        if e["type"] == "state":
            if state == DEFEND:
                total += e["t"] - since
            state, since = e["to"], e["t"]
    return total + (t_end - since if state == DEFEND else 0.0)


@pytest.mark.parametrize("rate", [0.3, 1.0])
def test_attack_rate_in_defend_matches_the_parameter_over_ten_minutes(rate):
    params = PlannerParams(attack_rate=rate, p_counter=0.0, p_abort=0.0)
    _, events, _ = drive(params, 600.0, seed=1, strike_every=2.5)
    timer = [e for e in events if e["type"] == "attack" and e["reason"] == "timer"]
    measured = len(timer) / defend_seconds(events, 600.0)
    assert abs(measured - rate) <= 0.1 * rate, (measured, rate)


def test_counters_follow_p_counter_in_the_players_direction():
    params = PlannerParams(attack_rate=0.0, p_counter=0.6, reaction_time=0.2, p_abort=0.0)
    _, events, chances = drive(params, 600.0, seed=2, strike_every=2.0)
    counters = [e for e in events if e["type"] == "attack" and e["reason"] == "counter"]
    assert chances > 250
    assert abs(len(counters) / chances - 0.6) < 0.06
    assert counters and all(e["direction"] == e["player_direction"] for e in counters)
    # and the directions are the player's: not all one class
    assert len({e["direction"] for e in counters}) == 8


def test_reaction_delays_average_reaction_time():
    for reaction in (0.1, 0.5):
        params = PlannerParams(attack_rate=0.0, p_counter=1.0, reaction_time=reaction, p_abort=0.0)
        _, events, _ = drive(params, 600.0, seed=3, strike_every=2.0)
        delays = [e["reaction_s"] for e in events if e["type"] == "attack" and e["reason"] == "counter"]
        assert len(delays) > 200
        assert abs(np.mean(delays) - reaction) <= 0.15 * reaction, (np.mean(delays), reaction)


def test_a_hit_always_aborts_an_attack():
    params = PlannerParams(attack_rate=2.0, p_counter=0.0, p_abort=0.0)
    _, events, _ = drive(params, 120.0, seed=4, hit_when=lambda t, t0: t - t0 >= 0.3)
    attacks = [e for e in events if e["type"] == "attack"]
    aborts = [e for e in events if e["type"] == "abort"]
    assert len(attacks) > 50
    assert len(aborts) == len(attacks)
    assert all(a["reason"] == "hit_by_player" for a in aborts)
    assert not any(e["type"] == "state" and e["reason"] == "attack_finished" for e in events)


def test_player_attacking_aborts_with_p_abort():
    params = PlannerParams(attack_rate=3.0, p_counter=0.0, p_abort=0.4)
    _, events, _ = drive(params, 600.0, seed=5, strike_every=0.7, strike_s=0.2)
    aborts = [e for e in events if e["type"] == "abort"]
    assert {e["reason"] for e in aborts} == {"player_attacking"}
    # each attack sees one or two strike begins in its 1 s; the abort share per attack is
    # 1 - (1 - p)^k for k begins: between p and 1 - (1 - p)^2
    attacks = [e for e in events if e["type"] == "attack"]
    share = len(aborts) / len(attacks)
    assert 0.4 - 0.05 < share < 1 - 0.6**2 + 0.05


def test_approach_ends_when_close_then_defends():
    planner = BehaviourPlanner(PlannerParams(close_distance=1.7), np.random.default_rng(0))
    assert planner.update(0.0, distance=3.0) == []
    assert planner.state == APPROACH
    events = planner.update(0.1, distance=1.69)
    assert planner.state == DEFEND
    assert events == [{"type": "state", "t": 0.1, "from": APPROACH, "to": DEFEND, "reason": "is_close"}]


def test_same_seed_same_decisions_and_another_seed_others():
    params = PlannerParams(attack_rate=0.8, p_counter=0.5, reaction_time=0.2, p_abort=0.5)
    a = drive(params, 120.0, seed=7, strike_every=1.7)[1]
    b = drive(params, 120.0, seed=7, strike_every=1.7)[1]
    c = drive(params, 120.0, seed=8, strike_every=1.7)[1]
    assert a == b
    assert a != c


def test_parameters_are_checked_and_can_change_between_frames():
    with pytest.raises(PlannerError, match="p_counter"):
        PlannerParams(p_counter=1.5)
    with pytest.raises(PlannerError, match="unknown planner parameter 'rate'"):
        PlannerParams.from_dict({"rate": 1.0})
    with pytest.raises(PlannerError, match="unknown planner parameter 'speed'"):
        PlannerParams().replace(speed=2.0)
    planner = BehaviourPlanner(PlannerParams(attack_rate=0.0), np.random.default_rng(0))
    planner.update(0.0, distance=0.0)
    assert planner.to_dict()["timer_due"] is None  # rate 0: never
    planner.set_params(planner.params.replace(attack_rate=50.0), 1.0)
    assert 1.0 < planner.to_dict()["timer_due"] < 2.0
    events = []
    for i in range(90, 270):
        events += planner.update(i / HZ, distance=0.0)
    assert any(e["type"] == "attack" and e["reason"] == "timer" for e in events)
    assert set(ABORTS) == {"hit_by_player", "player_attacking"}
