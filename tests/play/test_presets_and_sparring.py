"""Presets (the paper's A, D, C as JSON files) and the sparring virtual player."""

from __future__ import annotations

import json

import numpy as np
import pytest

from play.presets import BUILTIN, PRESET_DIR, Preset, load_preset, save_preset
from play.sources import open_source, parse_spec
from play.sparring import SparringPlayer, SparringStyle
from touche import ToucheError
from touche.geometry import blade_direction, blade_from_controller


def test_the_papers_presets():
    a, d, c = (load_preset(n) for n in ("A", "D", "C"))
    assert a.planner.attack_rate == 1.0 and a.planner.p_counter == 0.0 and a.planner.p_abort == 0.0
    assert d.planner.attack_rate == 0.3 and d.planner.p_counter >= 0.8 and d.planner.p_abort >= 0.8
    assert d.planner.reaction_time == 0.1
    assert a.animation == d.animation == "network" and c.animation == "clips"
    assert BUILTIN == ("A", "D", "C")


def test_a_designer_copies_edits_and_loads_a_preset(tmp_path):
    mine = tmp_path / "mine.json"
    save_preset(load_preset("D").with_params(attack_rate=0.6), mine)
    d = json.loads(mine.read_text())
    d["fight"] = {"fade_s": 0.3}
    mine.write_text(json.dumps(d))
    p = load_preset(mine)
    assert p.planner.attack_rate == 0.6 and p.fight_config().fade_s == 0.3
    with pytest.raises(ToucheError, match="built-in presets are not edited"):
        save_preset(p, PRESET_DIR / "D.json")
    for bad, why in (({**d, "colour": 1}, "unknown preset key 'colour'"), ({**d, "version": 2}, "version 2"),
                     ({**d, "planner": {"p_abort": 3}}, "p_abort"), ({**d, "fight": {"fad_s": 1}}, "unknown fight setting"),
                     ({**d, "format": "x"}, "not a fight preset")):
        with pytest.raises(ToucheError, match=why):
            Preset.from_dict(bad, "mine.json")
    mine.write_text("{broken")
    with pytest.raises(ToucheError, match="not valid JSON"):
        load_preset(mine)


def _blades(poses: np.ndarray) -> np.ndarray:
    return blade_from_controller(poses[:, 2])


def test_the_sparring_player_strikes_at_its_rate_after_the_approach():
    sp = SparringPlayer(SparringStyle(strike_rate=1.0, p_parry=0.0), seed=3)
    sp.open()
    sp.notice({"type": "state", "t": 2.0, "from": "approach", "to": "defend"})
    ts = np.arange(0, 120 * 90) / 90
    poses, _, _ = sp.read_many(ts)
    strikes = sp.player.strikes
    assert strikes and min(s.t0 for s in strikes) > 2.0
    # a strike every (reaction + the player's strike, recovery included + a wait of mean 1 / rate):
    # the reaction is lognormal about 0.55 s (mean ~0.57 s), the strike as long as the player makes it
    busy = np.mean([s.last_event - s.t0 for s in strikes])
    expected = 1.0 / (0.57 + busy + 1.0 / sp.style.strike_rate)
    per_s = len(strikes) / 118.0
    assert abs(per_s - expected) < 0.1 * expected, (per_s, expected, busy)  # ~2 sigma of 29 strikes
    assert len({s.label for s in strikes}) == 8
    speed = np.linalg.norm(np.diff(_blades(poses)[:, 0], axis=0), axis=1) * 90
    assert speed.max() > 3.0  # real strikes
    # the same seed, the same motion, read frame by frame or in blocks
    sp2 = SparringPlayer(SparringStyle(strike_rate=1.0, p_parry=0.0), seed=3)
    sp2.notice({"type": "state", "t": 2.0, "from": "approach", "to": "defend"})
    one = np.array([sp2.read(t).poses for t in ts[:400]])
    np.testing.assert_allclose(one, poses[:400], atol=1e-9)


def test_the_sparring_player_raises_its_sword_against_an_attack():
    style = SparringStyle(strike_rate=0.0, p_parry=1.0, parry_reaction_s=0.2, parry_hold_s=0.8)
    sp = SparringPlayer(style, seed=1)
    before, _, _ = sp.read_many(np.arange(0, 90) / 90)  # evaluated before the attack: the cache is dropped
    sp.notice({"type": "attack", "t": 1.0, "direction": 3, "reason": "timer"})  # the character strikes right
    poses, _, _ = sp.read_many(np.arange(0, 4 * 90) / 90)
    np.testing.assert_allclose(poses[:90], before)
    held = _blades(poses[int(1.5 * 90)][None])[0]
    d = blade_direction(held[None])[0]
    # a horizontal attack: the blade held up, across its path, in front of the face
    assert d[1] > 0.8
    head = poses[int(1.5 * 90), 0, :3]
    mid = held.mean(axis=0)
    assert 0.3 < head[2] - mid[2] < 0.7 and abs(mid[1] - head[1]) < 0.4
    rest = _blades(poses[int(3.5 * 90)][None])[0]
    assert blade_direction(rest[None])[0][1] < d[1]  # back to the guard
    assert sp.parries == [(1.2, 2.0, 3)]


def test_player_specs():
    assert parse_spec("simulated") == parse_spec("sparring") == {"kind": "sparring"}
    assert parse_spec("replay:a/b.h5:vp01") == {"kind": "replay", "path": "a/b.h5", "stream": "vp01"}
    assert parse_spec("udp:9000") == {"kind": "udp", "host": "127.0.0.1", "port": 9000}
    for bad in ("udp:x", "replay:", "vive", "openvr:1"):
        with pytest.raises(ToucheError, match="--player"):
            parse_spec(bad)
    with pytest.raises(ToucheError, match="replay"):
        open_source("replay:/no/such/file.h5")
    with pytest.raises(ToucheError, match="sparring strike_rate"):
        SparringStyle(strike_rate=-1)
