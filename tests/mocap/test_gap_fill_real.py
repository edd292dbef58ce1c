"""Gap filling on real captures: gaps cut out of complete trajectories, filled, compared with
what was recorded (``collector.mocap.gap_eval``; ``bench/bench_mocap.py --real`` prints the same
for every real trial)."""

from __future__ import annotations

import pytest

from collector.mocap.c3d import read_c3d
from collector.mocap.clean import FILL_METHODS, clean
from collector.mocap.gap_eval import complete_markers, evaluate


@pytest.mark.slow
def test_cut_gaps_of_5_to_40_frames_are_filled_far_better_than_linear(shared_data):
    """Vicon Nexus trial (100 Hz, 580 frames, a box and an upper body, 38 complete markers):
    12 rounds, each cutting one gap of 5-40 frames out of a quarter of them at once (0.055-0.082
    over seeds 0-5)."""
    m = read_c3d(shared_data / "vicon-nexus" / "Vicon.c3d")
    assert complete_markers(m) == 38
    s = evaluate(m, rounds=12, seed=0)
    assert s.cut_frames > 2000 and s.linear_m > 0.005  # real motion: a line misses by centimetres
    assert s.covered >= 0.95
    assert s.ratio <= 0.1, (s.rmse_m, s.linear_m)
    assert s.methods["rigid"] > s.methods["pattern"] > 0 and s.methods["low_rank"] > 0


@pytest.mark.slow
def test_fast_low_rate_motion_is_filled_at_under_a_tenth_of_linear(shared_data):
    """The 50 Hz full-body gait trial (89 frames, 1.8 s, three markers per segment, 9 complete):
    gaps of 5-40 frames are up to 45 % of the take (0.065-0.079 over seeds 0-7 at 32 rounds;
    0.11-0.25 with rigid, pattern and spline fills alone)."""
    m = read_c3d(shared_data / "c3d-encodings" / "pc_real.c3d")
    s = evaluate(m, rounds=16, seed=0)
    assert s.covered >= 0.95 and s.linear_m > 0.05
    assert s.ratio <= 0.1, (s.rmse_m, s.linear_m)
    assert s.methods["two_markers"] > 0 and s.methods["low_rank"] > 0


def test_every_gap_of_a_real_trial_is_reported(shared_data):
    """Each gap: the method and its donors, the expected error measured on cut stretches of the
    same marker (and linear interpolation's), or why it stayed open."""
    m = read_c3d(shared_data / "vicon-nexus" / "Vicon.c3d")
    _, report = clean(m, {"target_rate": None})
    fills = [g for v in report["markers"].values() for g in v["gap_fills"]]
    assert len(fills) == report["summary"]["gaps"] > 20
    for g in fills:
        assert g["stop"] > g["start"]
        if g["method"] is None:
            assert g["reason"]
            continue
        assert g["method"] in FILL_METHODS
        assert bool(g.get("donors")) == (g["method"] != "spline")
        if g["trials"]:
            assert 0 <= g["expected_error_m"] < 0.05 and g["linear_error_m"] >= 0
        if "blend" in g:  # averaged with a second fill, weighted by the expected errors
            b = g["blend"]
            assert b["method"] != g["method"] and 0 < b["weight"] <= 0.5 and bool(b["donors"]) == (b["method"] != "spline")
    assert sum(g["method"] is not None for g in fills) / len(fills) > 0.9
    assert any("blend" in g for g in fills)
