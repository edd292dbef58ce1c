"""Strike measures and the segmenter on motion with known answers, made here."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from collector.calibration import agreement, virtual_streams
from collector.sample import generate_stream
from collector.strike_segments import find_strikes
from collector.strike_stats import StrikeTable, compare, overlap, summary
from touche.data import GestureStream, SegmentFlag
from touche.data.schema import CLASSES

FPS = 90.0


def _ease(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)


def arc_stream() -> tuple[GestureStream, tuple[int, int]]:
    """The blade (1 m) turns in the view plane: a wind-up from up to left in 0.3 s, then a
    strike from left over the top to right in 0.5 s (a half circle of the tip: path pi m,
    chord 2 m, bulge 1 m). The left hand holds the hilt for the first half, then lets go."""
    t = np.arange(0.0, 3.0, 1.0 / FPS)
    theta = np.full(len(t), np.pi / 2)
    wind, strike = (t >= 1.0) & (t < 1.3), (t >= 1.3) & (t < 1.8)
    theta[wind] = np.pi / 2 + np.pi / 2 * _ease((t[wind] - 1.0) / 0.3)
    theta[strike] = np.pi - np.pi * _ease((t[strike] - 1.3) / 0.5)
    theta[t >= 1.8] = 0.0
    blade = np.column_stack([np.cos(theta), np.sin(theta), np.zeros(len(t))])
    q = np.stack([Rotation.align_vectors([b], [[0.0, 0.0, -1.0]])[0].as_quat() for b in blade])
    right = np.column_stack([np.tile([0.0, 1.2, -0.4], (len(t), 1)), q])
    left = right.copy()
    left[:, 0] -= np.where(t < 1.5, 0.1, 0.5)
    head = np.tile([0.0, 1.6, 0.0, 0.0, 0.0, 0.0, 1.0], (len(t), 1))
    span = (int(round(1.3 * FPS)), int(round(1.8 * FPS)))
    s = GestureStream.from_segments("arc", t, head, left, right, [(span[0], span[1], 3)])
    return s, span


def test_measures_of_a_half_circle():
    s, _ = arc_stream()
    table = StrikeTable()
    table.add(s, s.segments)
    m = {k: v[0] for k, v in table.strikes.items()}
    assert m["duration_s"] == pytest.approx(0.5, abs=0.012)
    assert m["path_m"] == pytest.approx(np.pi, rel=0.02)
    assert m["curvature"] == pytest.approx(0.5, abs=0.02)
    assert m["mean_speed"] == pytest.approx(np.pi / 0.5, rel=0.06)  # smoothing spills a little out
    assert m["peak_speed"] == pytest.approx(1.875 * np.pi / 0.5, rel=0.1)  # min-jerk; the 30 ms smoothing takes ~8 %
    assert m["peak_at"] == pytest.approx(0.5, abs=0.03)
    assert 1.0 < m["early_turn"] < 1.45  # the first third goes up (~71 deg) from the chord to the right: counterclockwise
    assert m["peak_hand_speed"] < 1e-6  # the hand only turns
    assert m["windup_s"] == pytest.approx(0.3, abs=0.06)
    assert np.isnan(m["windup_height_m"])  # a strike to the right: no wind-up height
    # the wind-up stops dead before the strike (both min-jerk): the blade is still in the turn,
    # and the wind-up (a quarter circle in 0.3 s) peaks at 0.83 of the strike (a half circle in 0.5 s)
    assert m["turn_slowest"] < 0.05  # (the 30 ms smoothing keeps a little)
    assert 0.01 < m["turn_still_s"] < 0.06  # the wind-up's last ~26 ms under a tenth of the peak; the strike's slow start is in its segment
    assert m["windup_peak"] == pytest.approx((np.pi / 2 / 0.3) / (np.pi / 0.5), rel=0.1)
    assert m["head_travel_m"] == 0.0 and m["head_peak_speed"] < 1e-9  # the head stays
    assert table.streams["hands_together"] == [pytest.approx(1.5 / 3.0, abs=0.01)]
    profile = table.profiles[0]
    assert profile.max() == pytest.approx(1.0) and profile[0] < 0.3 and profile[-1] < 0.3


def test_the_blades_turn_into_the_cut():
    """A cut to the right whose blade turns in the plane of ahead and right, from pointing left
    through ahead to pointing right: the angles from ahead towards the cut at its first, middle
    and last frame, and the turn between the first and the last; mirrored alike."""
    from touche.features.gesture import mirror_stream

    t = np.arange(0.0, 1.5, 1.0 / FPS)
    u = _ease((t - 0.5) / 0.5)
    theta = np.pi - np.pi * u
    blade = np.column_stack([np.cos(theta), np.zeros(len(t)), -np.sin(theta)])
    q = np.stack([Rotation.align_vectors([b], [[0.0, 0.0, -1.0]])[0].as_quat() for b in blade])
    right = np.column_stack([np.tile([0.2, 1.2, -0.4], (len(t), 1)), q])
    left = right.copy()
    left[:, 0] -= 0.1
    head = np.tile([0.0, 1.6, 0.0, 0.0, 0.0, 0.0, 1.0], (len(t), 1))
    a, b = int(round(0.5 * FPS)), int(round(1.0 * FPS)) + 1
    s = GestureStream.from_segments("cut", t, head, left, right, [(a, b, 3)])
    turned = np.pi / 2 - theta  # from ahead towards the right
    for stream in (s, mirror_stream(s)):
        table = StrikeTable()
        table.add(stream, stream.segments)
        m = {k: v[0] for k, v in table.strikes.items()}
        assert m["blade_start"] == pytest.approx(turned[a], abs=1e-6) and turned[a] == pytest.approx(-np.pi / 2)
        assert m["blade_mid"] == pytest.approx(turned[a + (b - a - 1) // 2], abs=1e-6)
        assert m["blade_end"] == pytest.approx(turned[b - 1], abs=1e-6) and turned[b - 1] == pytest.approx(np.pi / 2)
        assert m["blade_turn"] == pytest.approx(np.pi, abs=1e-6)


def test_a_strike_from_rest_has_no_turn():
    s, _ = arc_stream()
    still = s.t < 1.3  # no wind-up: the blade rests at its start until the strike
    s.right[still, 3:] = s.right[int(round(1.3 * FPS)), 3:]
    table = StrikeTable()
    table.add(s, s.segments)
    assert all(np.isnan(table.strikes[k][0]) for k in ("turn_slowest", "turn_still_s", "windup_peak"))


def test_the_segmenter_finds_the_strike_not_its_windup():
    s, (a, b) = arc_stream()
    seg = find_strikes(s)
    assert len(seg) == 1 and CLASSES[int(seg["label"][0])] == "right"
    assert int(seg["flags"][0]) == int(SegmentFlag.PROPOSED)
    assert a <= seg["start"][0] < seg["stop"][0] <= b and (seg["stop"][0] - seg["start"][0]) > 0.5 * (b - a)


def test_the_segmenter_agrees_with_a_virtual_players_takes():
    s = generate_stream("vp", subject="vp", height_m=1.8, handedness="left", reps=2, seed=21)
    ag = agreement(s)
    assert ag.found >= 0.8 * ag.takes and ag.same_class >= 0.9 * ag.found


def test_summaries_and_overlap():
    assert summary(np.array([1.0, 2.0, 3.0, 4.0, 5.0])) == {"n": 5, "median": 3.0, "q1": 2.0, "q3": 4.0}
    a, b = summary(np.arange(10.0)), summary(np.arange(10.0) + 2)
    assert overlap(a, b) and not overlap(a, summary(np.arange(10.0) + 20))


@pytest.mark.slow
def test_the_calibrated_player_overlaps_the_real_strikes(shared_data):
    from collector.calibration import real_streams, table_of

    real = table_of(real_streams(shared_data))
    virt = table_of(virtual_streams(reps=5), takes_only=True)
    result = compare(virt, real)
    assert real.n_strikes >= 20
    # judged where both sides hold at least MIN_JUDGED values (the real wind-up height: 3 strikes)
    judged = [m for m, d in result.items() if d["judged"]]
    assert len(judged) >= len(result) - 3, judged
    missed = {m: (d["virtual"], d["real"]) for m, d in result.items() if d["judged"] and not d["overlap"]}
    assert not missed, missed


def test_fast_motion_between_strikes_is_measured():
    s, (a, b) = arc_stream()
    two = GestureStream.from_segments("arc", s.t, s.head, s.left, s.right, [(int(0.2 * FPS), int(0.5 * FPS), 3), (a, b, 3)])
    table = StrikeTable()
    table.add(two, two.segments)
    assert 0.2 < table.streams["fast_between"][0] < 0.45  # the 0.3 s wind-up, of the 0.8 s between the two
    one = StrikeTable()
    one.add(s, s.segments)
    assert np.isnan(one.streams["fast_between"][0])  # one strike: nothing between
