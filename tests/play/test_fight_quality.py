"""The fight with well-trained models (quick presets): what a designer expects of a fight.

- ``touche play`` with the sparring player for 60 s, preset D then A: the stats agree with the
  log, D attacks less on its own than A and counters, the same seed gives the same stats;
- recorded strikes as the player (``replay:``): D blocks at least 80 % of those that reach it;
- ten minutes of fighting: the character stays on the floor and its bones stretch < 3 %.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from play.model import Play, PlaySpec
from play.stats import fight_stats, without_timing
from tests.play.conftest import touche

# the quick presets train for minutes (more on a loaded machine) before the first test
pytestmark = [pytest.mark.slow, pytest.mark.timeout(2400)]
FEET = ("left_foot", "right_foot", "left_toe", "right_toe")


def _play(runs, out, preset: str, seed: int = 0):
    touche("play", "--gesture-run", runs["gesture"], "--defence-run", runs["defence"], "--mocap", runs["mocap"],
           "--player", "simulated", "--preset", preset, "--seconds", "60", "--seed", str(seed),
           "--log", out / f"{preset}{seed}.jsonl", "--stats", out / f"{preset}{seed}.json", "--quiet")
    stats = json.loads((out / f"{preset}{seed}.json").read_text())
    events = [json.loads(line) for line in (out / f"{preset}{seed}.jsonl").read_text().splitlines()]
    assert stats == fight_stats(events)  # the stats and the log agree
    return stats


def test_sixty_seconds_of_d_and_of_a_against_the_sparring_player(quick_runs, tmp_path):
    """Two seeds each: D attacks less on its own and counters, A never counters; the same seed
    gives the same stats.

    Blocks are not compared here: against the calibrated sparring player a minute holds about 8
    strikes that reach the character, and over six 60 s fights D blocked 52 of 55 and A 47 of 54
    (5-16 a fight), too close for a minute to order them. How well D blocks is
    ``test_d_blocks_most_recorded_strikes_that_reach_it``."""
    d = [_play(quick_runs, tmp_path, "D", seed) for seed in (0, 1)]
    a = [_play(quick_runs, tmp_path, "A", seed) for seed in (0, 1)]
    total = lambda runs, key: sum(r[key] for r in runs)  # noqa: E731
    # RandomTimer attacks per second of Defend: the presets' 0.3 against 1.0
    assert all(x["attack_rate_measured"] < y["attack_rate_measured"] for x, y in zip(d, a))
    assert total(d, "attacks") - total(d, "counters") < total(a, "attacks")
    assert total(d, "counters") > 0 and total(a, "counters") == 0
    assert all(x["counter_same_direction"] == 1.0 for x in d if x["counters"])
    (tmp_path / "again").mkdir()
    assert without_timing(_play(quick_runs, tmp_path / "again", "D", 0)) == without_timing(d[0])


def test_d_blocks_most_recorded_strikes_that_reach_it(quick_runs):
    blocked = reached = 0
    for stream in ("vp01", "vp03", "vp05", "vp07"):  # heights 1.56 to 1.88 m, one left-handed
        spec = PlaySpec(gesture_run=str(quick_runs["gesture"]), defence_run=str(quick_runs["defence"]),
                        mocap=str(quick_runs["mocap"]), player=f"replay:{quick_runs['sample']}:{stream}",
                        preset="D", seconds=None)
        stats = Play.from_spec(spec).run()
        blocked, reached = blocked + stats["blocked"], reached + stats["reached"]
    assert reached > 100
    assert blocked / reached >= 0.8, (blocked, reached)


def test_ten_minutes_on_the_floor_with_bones_that_keep_their_length(quick_runs):
    spec = PlaySpec(gesture_run=str(quick_runs["gesture"]), defence_run=str(quick_runs["defence"]),
                    mocap=str(quick_runs["mocap"]), player="simulated", preset="D", seconds=600.0, seed=1)
    play = Play.from_spec(spec)
    sk = play.fight.library.skeleton
    bones = np.array([(p, c) for p, c in sk.bones() if p > 0])
    rest = sk.rest_positions()
    length = np.linalg.norm(rest[bones[:, 1]] - rest[bones[:, 0]], axis=1)
    feet = [sk.index(n) for n in FEET]
    worst = {"stretch": 0.0, "low": np.inf, "high": -np.inf, "root": 0.0}

    def check(kind, r):
        if kind != "frame":
            return
        joints, _ = r.character_world()
        stretch = np.abs(np.linalg.norm(joints[bones[:, 1]] - joints[bones[:, 0]], axis=1) / length - 1).max()
        lowest = joints[feet, 1].min()
        worst.update(stretch=max(worst["stretch"], stretch), low=min(worst["low"], lowest),
                     high=max(worst["high"], lowest), root=max(worst["root"], abs(joints[0, 1])))

    play.subscribe(check)
    stats = play.run()
    assert stats["frames"] == 600 * 90 and stats["attacks"] > 50
    assert worst["stretch"] < 0.03, worst
    assert worst["root"] < 1e-6, worst  # the root on the floor
    # a foot always on the floor: the studio's clips reach 0.7 cm below it, the blends a little more
    # (CI saw -2.25 cm once and above -2 cm on the same code: the defence trains on torch's threads)
    assert -0.03 < worst["low"] and worst["high"] < 0.05, worst
