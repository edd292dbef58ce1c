"""A live source: poses streamed over UDP (a stand-in game engine) drive a fight at the wall clock."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np

from collector.devices.udp import UdpDevice
from play.model import Play
from play.presets import load_preset
from tests.play.conftest import ROOT
from tests.play.helpers import library, random_network, random_recognizer
from touche.runtime.fight import Fight


def test_a_fight_over_udp_runs_in_real_time_and_ends_when_the_engine_stops():
    lib = library()
    preset = load_preset("D")
    fight = Fight(random_recognizer(), lib, random_network(lib.skeleton.n_joints), preset.planner, preset.fight_config())
    dev = UdpDevice(port=0, timeout_s=0.5)
    dev.open()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    sender = subprocess.Popen([sys.executable, "-m", "collector.devices.udp_sender", "--port", str(dev.port),
                               "--seconds", "2.5", "--rate", "90"], env=env, cwd=ROOT)
    try:
        play = Play(fight, dev, preset=preset, seconds=10.0)
        assert play.realtime  # a live source runs at the wall clock
        frames = []
        play.subscribe(lambda kind, r: frames.append(r) if kind == "frame" else None)
        stats = play.run()
    finally:
        sender.wait(timeout=30)
        dev.close()
    end = play.events[-1]
    assert end["type"] == "end" and end["reason"].startswith("device lost")  # the engine stopped sending
    # its stream, plus the silence before it (the sender's start-up: ~0.5 s, 1.2 s on a loaded
    # 2-core machine) and the 0.5 s after it that count as lost; far short of the 10 s asked for
    assert 150 <= stats["frames"] <= 2.5 * 90 + 180
    assert stats["realtime_factor"] < 1.5  # paced by the clock, not run flat out
    tips = np.array([r.to_dict()["player_blade"][0] for r in frames])
    # the stream arrived (loopback UDP keeps what a busy receiver has not read yet) ...
    assert dev.stats.received > 0.5 * 2.5 * 90, dev.stats
    # ... and the fight's poses came from it: they change. How many distinct poses the fight
    # sees depends on the machine's load (a starved sender catches up in bursts, and the
    # receiver keeps the latest of each burst; CI saw 41, and 6 on a slow day), so only a
    # floor above a still pose.
    assert len({tuple(t) for t in tips}) > 3
    assert np.ptp(tips, axis=0).max() > 0.3
