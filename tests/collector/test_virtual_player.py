"""The virtual player's strikes, judged from the recorded poses only."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from collector.player_moves import NO_MOVES
from collector.sample import generate_stream
from collector.virtual_player import PlayerStyle, StrikeRanges, VirtualPlayer
from tests.collector.helpers import follows_schema, segment_directions
from touche.data import SegmentFlag
from touche.geometry import blade_from_controller


@pytest.fixture(scope="module", params=[("right", 1.62, 11), ("left", 1.91, 12)], ids=["right", "left"])
def stream(request):
    hand, height, seed = request.param
    return generate_stream("vp", subject="vp", height_m=height, handedness=hand, reps=3, seed=seed)


def test_segments_are_balanced_and_follow_schema_v1(stream):
    follows_schema(stream)
    seg = stream.segments
    good = seg[(seg["flags"].astype(np.int64) & ~int(SegmentFlag.HESITATION)) == 0]
    assert np.bincount(good["label"], minlength=9)[1:].tolist() == [3] * 8
    assert np.all(seg["prompted"] >= 1)


def test_each_strike_moves_the_blade_in_its_class_direction(stream):
    cos = segment_directions(stream)
    taps = (stream.segments["flags"] & SegmentFlag.TOO_SHORT) != 0
    assert np.all(cos[~taps] > 0.85), np.round(cos, 2)
    assert np.mean(cos[~taps]) > 0.95


def test_wrong_direction_takes_are_labelled_with_the_direction_struck():
    s = generate_stream("vp", subject="vp", height_m=1.75, handedness="right", reps=4, seed=5,
                        style=PlayerStyle(p_wrong_direction=0.3))
    wrong = (s.segments["flags"] & SegmentFlag.WRONG_DIRECTION) != 0
    assert wrong.sum() >= 3
    assert np.all(s.segments["label"][wrong] != s.segments["prompted"][wrong])
    assert np.all(segment_directions(s)[wrong] > 0.85)


def test_grip_two_hands_on_the_hilt_and_plausible_heights(stream):
    gap = np.linalg.norm(stream.right[:, :3] - stream.left[:, :3], axis=1)
    grip = stream.attrs["grip_m"]
    assert 0.08 <= grip <= 0.20
    upper, lower = (stream.right, stream.left) if stream.handedness == "right" else (stream.left, stream.right)
    blade = blade_from_controller(upper, 1.0)
    # the same grip, on the blade's line, whenever both hands hold the hilt (a free hand may pass at that distance)
    off_line = np.linalg.norm(np.cross(lower[:, :3] - upper[:, :3], blade[:, 0] - blade[:, 1]), axis=1)
    on_hilt = (np.abs(gap - grip) < 1e-3) & (off_line < 1e-3)
    assert on_hilt.mean() > 0.2
    # the lower hand sits on the hilt, behind the upper one (away from the tip)
    towards_tip = np.einsum("ij,ij->i", lower[:, :3] - upper[:, :3], blade[:, 0] - blade[:, 1])
    assert np.all(towards_tip[on_hilt] < 0)
    # it lets go only around a take (a one-handed strike) and comes back
    near_take = np.zeros(stream.n_frames, bool)
    for seg in stream.segments:
        near_take[max(0, seg["start"] - int(2.5 * stream.fps)):seg["stop"] + int(3 * stream.fps)] = True
    assert np.all(near_take[~on_hilt]) and on_hilt[-1]
    eye = stream.head[:, 1]
    assert abs(np.median(eye) - 0.93 * stream.height_m) < 0.06
    assert np.ptp(eye) > 0.01  # breathing, leaning


@pytest.mark.parametrize("two_handed, apart", [(1.0, False), (0.0, True)])
def test_one_handed_strikes_follow_the_players_habit(two_handed, apart):
    ranges = StrikeRanges(two_handed_players=two_handed, one_hand=(1.0, 1.0))
    s = generate_stream("vp", subject="vp", height_m=1.75, handedness="right", reps=1, seed=4, ranges=ranges,
                        moves=NO_MOVES)  # the strikes alone (a jab between strikes lets go too)
    gap = np.linalg.norm(s.right[:, :3] - s.left[:, :3], axis=1)
    if not apart:
        assert np.ptp(gap) < 1e-3  # never lets go
        return
    good = s.segments[(s.segments["flags"] & SegmentFlag.TOO_SHORT) == 0]  # not the fumbled taps
    for seg in good:  # every strike one-handed: the free hand out at its side
        assert gap[seg["start"]:seg["stop"]].max() > 0.3
    for a, b in itertools.pairwise(good):  # and back on the hilt between strikes
        assert np.abs(gap[a["stop"]:b["start"]] - s.attrs["grip_m"]).min() < 1e-3


def test_idle_motion_between_strikes_and_yaw_drift(stream):
    idle = stream.label == 0
    upper = stream.right if stream.handedness == "right" else stream.left  # the hand that strikes (the other may let go)
    speed = np.linalg.norm(np.diff(upper[:, :3], axis=0), axis=1) * stream.fps
    assert np.median(speed[idle[1:]]) > 0.005  # never frozen
    assert np.percentile(speed[~idle[1:]], 90) > 1.0  # strikes are fast
    presses = (stream.segments["stop"] - stream.segments["start"]) / stream.fps
    assert presses.std() > 0.03  # durations vary


def test_same_seed_same_motion_and_different_seed_differs():
    a = VirtualPlayer(seed=3)
    b = VirtualPlayer(seed=3)
    c = VirtualPlayer(seed=4)
    for p in (a, b, c):
        p.prompt(3, 0.0)
    t = np.linspace(0, 3, 271)
    np.testing.assert_array_equal(a.evaluate(t)[0], b.evaluate(t)[0])
    assert not np.allclose(a.evaluate(t)[0], c.evaluate(t)[0])
    # evaluating one frame at a time gives the same as a block (real time == generation)
    one = np.stack([a.evaluate([x])[0][0] for x in t[::30]])
    np.testing.assert_allclose(one, a.evaluate(t[::30])[0], atol=1e-12)


def test_quaternions_are_continuous(stream):
    for pose in (stream.head, stream.left, stream.right):
        q = pose[:, 3:].astype(np.float64)
        assert np.all(np.einsum("ij,ij->i", q[1:], q[:-1]) > 0.9)


def test_height_and_arm_length_scale_the_motion():
    def reach(**kw):  # the hand's extent from the head: the body's steps move both and do not scale with the arm
        s = generate_stream("vp", subject="vp", handedness="right", reps=1, seed=2, **kw)
        return np.ptp(s.right[:, :3] - s.head[:, :3], axis=0).max(), np.median(s.head[:, 1])

    short_reach, short_eye = reach(height_m=1.55)
    tall_reach, tall_eye = reach(height_m=1.95)
    long_arms, _ = reach(height_m=1.55, arm_length_m=0.9)
    assert tall_eye - short_eye > 0.3
    assert tall_reach > short_reach and long_arms > 1.15 * short_reach


@pytest.mark.parametrize("handedness", ["right", "left"])
def test_the_bend_habit_sets_which_way_the_strikes_curve(handedness):
    """``bend_habit`` 1: every strike bends counterclockwise as a right-hander sees it (the
    mirrored way for a left-hander), as the real strikes do; 0: the other way."""
    from collector.calibration import table_of
    turns = {}
    for habit in (0.0, 1.0):
        s = generate_stream("vp", subject="vp", height_m=1.75, handedness=handedness, reps=2, seed=6,
                            ranges=StrikeRanges(bend_habit=(habit, habit)), moves=NO_MOVES)
        turns[habit] = np.median(table_of([s], takes_only=True).values("early_turn"))
    assert turns[1.0] > 0.1 and turns[0.0] < -0.1, turns


@pytest.mark.parametrize("handedness", ["right", "left"])
def test_cuts_down_start_from_the_players_raise(handedness):
    """A cut down starts with the blade pulled to the player's one raise (back over the lower
    hand's shoulder); the other cuts start against their own direction."""
    vp = VirtualPlayer(seed=4, handedness=handedness, ranges=StrikeRanges(raise_pull=(1.0, 1.0)), moves=NO_MOVES)
    assert vp.raise_dir[0] * vp.side < 0 and vp.raise_dir[1] > 0.5 and vp.raise_dir[2] > 0  # up, back, the other side
    for i, label in enumerate((4, 5, 6, 1, 3, 7)):
        k = vp.prompt(label, 1.0 + 5.0 * i)
        start = (k.S - k.PS) / np.linalg.norm(k.S - k.PS)
        if label in (4, 5, 6):
            assert np.allclose(start, vp.raise_dir, atol=1e-6)
        else:
            assert k.raise_offset is None and start @ vp.raise_dir < 0.99


@pytest.mark.parametrize("ranges", [StrikeRanges(), StrikeRanges(flow=(0.0, 0.0), wind_tempo=(0.2, 1.0))], ids=["flowing", "stopping"])
def test_the_blade_never_jumps(ranges):
    """Over many players and every class, no controller turns more than ~50 degrees in one
    frame: the blade swings about the hands (in wind-ups, recoveries and moves), never through
    them or through straight back. (Straight blends of the tip flipped ~2.5 % of strikes.)"""
    worst = 1.0
    for seed in range(12):
        vp = VirtualPlayer(seed=seed, height_m=1.5 + 0.04 * seed, handedness="left" if seed % 2 else "right", ranges=ranges)
        t, rng = 0.0, np.random.default_rng(seed)
        for label in rng.permutation(np.repeat(np.arange(1, 9), 2)):
            t = vp.prompt(int(label), t).last_event + 0.3
        poses, _ = vp.evaluate(np.arange(0.0, vp.busy_until + 1.0, 1.0 / 90.0))
        for j in (1, 2):
            q = poses[:, j, 3:]
            worst = min(worst, float(np.abs(np.einsum("ij,ij->i", q[1:], q[:-1])).min()))
    assert worst > 0.9, worst


def test_the_wind_up_flows_into_the_strike():
    """With ``flow`` the strike starts before the wind-up ends, so the tip does not stop in the
    turn (real cuts: slowest 0.13 of the peak, ``bench/bench_calibration.py``); without it the
    tip stops dead. The strike still ends where it did, and the button is pressed in the turn."""
    from collector.calibration import table_of
    slowest = {}
    for flow in ((0.0, 0.0), (0.8, 0.8)):
        s = generate_stream("vp", subject="vp", height_m=1.75, handedness="right", reps=2, seed=6,
                            ranges=StrikeRanges(flow=flow), moves=NO_MOVES)
        table = table_of([s], takes_only=True)
        slowest[flow] = (np.median(table.values("turn_slowest")), np.median(table.values("turn_still_s")))
    assert slowest[(0.0, 0.0)][0] < 0.04 and slowest[(0.0, 0.0)][1] > 0.05, slowest
    assert slowest[(0.8, 0.8)][0] > 0.08 and slowest[(0.8, 0.8)][1] < 0.02, slowest
    vp = VirtualPlayer(seed=3, ranges=StrikeRanges(flow=(0.8, 0.8)))
    for i, label in enumerate(range(1, 9)):
        k = vp.prompt(label, 6.0 * i)
        wind, strike = k.durations[:2]
        assert k.flow == pytest.approx(min(0.8 * wind, 0.5 * strike))
        assert k.t_strike == pytest.approx(k.t0 + wind - k.flow) and k.t_follow == pytest.approx(k.t_strike + strike)
        assert k.t_strike - 0.1 <= k.press <= k.t_wound + 0.06
    late = VirtualPlayer(seed=3, ranges=StrikeRanges(flow=(3.0, 3.0))).prompt(5, 0.0)  # more than the whole wind-up
    assert late.t0 <= late.t_strike < late.t_wound


def test_the_body_steps_with_the_strike_and_back():
    """``body_follow`` / ``body_lunge``: the body (head and hands together) goes along the cut,
    ahead in a cut down, and comes back over the recovery; everything else is as without it."""
    still = StrikeRanges(body_follow=(0.0, 0.0), body_lunge=(0.0, 0.0))
    steps = StrikeRanges(body_follow=(0.3, 0.3), body_lunge=(0.5, 0.5))
    players = [VirtualPlayer(seed=9, ranges=r, moves=NO_MOVES) for r in (still, steps)]
    down = [p.prompt(5, 1.0) for p in players]  # a cut straight down
    assert down[0].body is None and down[1].body is not None
    t = np.arange(0.0, down[1].last_event + 1.0, 1.0 / 90.0)
    (a, _), (b, _) = (p.evaluate(t) for p in players)
    moved = b[..., :3] - a[..., :3]
    np.testing.assert_allclose(moved[:, 1], moved[:, 0], atol=1e-9)  # the hands go as the head goes
    np.testing.assert_allclose(moved[:, 2], moved[:, 0], atol=1e-9)
    np.testing.assert_allclose(b[..., 3:], a[..., 3:], atol=1e-12)  # nothing turns
    k = down[1]
    at_end = moved[np.searchsorted(t, k.t_follow), 0]
    yaw = players[1].yaw0 + players[1]._yaw(np.array([k.t_follow]))[0, 0]
    ahead = np.array([-np.sin(yaw), 0.0, -np.cos(yaw)])
    assert 0.75 * 0.3 - 1e-9 <= -at_end[1] <= 1.25 * 0.3 + 1e-9  # down by the follow (times the strike's jitter)
    assert at_end @ ahead == pytest.approx(-at_end[1] * 0.5 / 0.3, rel=1e-6)  # ahead by the lunge
    assert np.abs(moved[t < k.t_strike]).max() == 0.0 and np.abs(moved[t >= k.t_end]).max() < 1e-12


def test_a_lagging_blade_turns_late_between_the_same_ends():
    """``blade_lag`` > 1: the blade's turn follows the strike's progress to that power, so the
    cut starts and ends where it would, the hands' path is the same, and in between the blade
    still points further against the cut."""
    from collector.virtual_player import _blade_arc

    d = np.array([1.0, 0.0, 0.0])
    arc = {"PS": np.array([-0.3, 1.2, -0.3]), "PE": np.array([0.3, 1.2, -0.3]), "sweep": 3.0, "lead": 0.5,
           "curvature": 0.0, "hand_bulge": 0.3, "lift": 0.0}
    sp = np.linspace(0.0, 1.0, 11)
    T1, P1 = _blade_arc(d, arc | {"blade_lag": 1.0}, sp)
    T2, P2 = _blade_arc(d, arc | {"blade_lag": 2.0}, sp)
    np.testing.assert_allclose(T2[[0, -1]], T1[[0, -1]])
    np.testing.assert_allclose(P2, P1)
    along = lambda T, P: ((T - P) / np.linalg.norm(T - P, axis=1, keepdims=True)) @ d  # noqa: E731
    assert np.all(along(T2, P2)[1:-1] < along(T1, P1)[1:-1])
    T0, _ = _blade_arc(d, arc, sp)  # a strike planned before the field: no lag
    np.testing.assert_allclose(T0, T1)
    for bad in ((0.0, 1.0), (1.0, float("nan")), (2.0, 1.0)):
        with pytest.raises(ValueError, match="blade_lag"):
            StrikeRanges(blade_lag=bad)
