"""The prompted session: balanced order, labels from presses, flags, redo, device loss."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from collector.session import Session, SessionConfig, SessionError, Subject, balanced_order
from touche.data import SegmentFlag, make_segments
from touche.data.gestures import check_segments


def test_balanced_order_is_seeded_and_balanced():
    a = balanced_order(tuple(range(1, 9)), 5, seed=3)
    assert a == balanced_order(tuple(range(1, 9)), 5, seed=3)
    assert a != balanced_order(tuple(range(1, 9)), 5, seed=4)
    assert np.bincount(a, minlength=9)[1:].tolist() == [5] * 8
    assert all(x != y for x, y in itertools.pairwise(a))


def _drive(session, presses, n_frames, ok=None, tracked=None):
    """Press the button over the given frame ranges; returns every event."""
    button = np.zeros(n_frames, bool)
    for a, b in presses:
        button[a:b] = True
    events = session.start(0.0)
    for i in range(n_frames):
        events += session.step(i, i / 90.0, bool(button[i]), True if ok is None else bool(ok[i]),
                               True if tracked is None else bool(tracked[i]))
    return events


def test_presses_become_takes_of_the_prompted_class_and_bad_ones_are_flagged_and_asked_again():
    cfg = SessionConfig(reps=1, classes=(1, 2, 3), seed=0, countdown_s=0.1, gap_s=0.1, rest_every=0,
                        min_press_s=0.15, max_press_s=1.0)
    s = Session(config=cfg, subject=Subject("s01"))
    plan = list(s.plan)
    # a good take, a tap (too short), a long hold (too long), then two good takes
    presses = [(30, 60), (90, 95), (120, 230), (260, 290), (320, 350)]
    events = _drive(s, presses, 400)
    takes = [e.take for e in events if e.kind == "take"]
    assert [(k.start, k.stop) for k in takes] == presses
    assert [k.prompted for k in takes] == [plan[0], plan[1], plan[1], plan[1], plan[2]]
    assert takes[1].flags == SegmentFlag.TOO_SHORT
    assert takes[2].flags == SegmentFlag.TOO_LONG
    assert [k.flags for k in (takes[0], takes[3], takes[4])] == [0, 0, 0]
    assert s.done and s.good_takes == 3
    assert s.counts()[1:4].tolist() == [1, 1, 1]
    prompts = [e.label for e in events if e.kind == "prompt"]
    assert prompts == [plan[0], plan[1], plan[1], plan[1], plan[2]]


def test_press_outside_a_prompt_is_not_a_take():
    cfg = SessionConfig(reps=1, classes=(4,), countdown_s=1.0, gap_s=0.1, rest_every=0)
    s = Session(config=cfg)
    events = _drive(s, [(10, 40), (100, 130)], 200)  # the first press is during the countdown
    takes = [e.take for e in events if e.kind == "take"]
    assert [(k.start, k.stop, k.label) for k in takes] == [(100, 130, 4)]


def test_button_held_through_the_prompt_needs_a_release_first():
    cfg = SessionConfig(reps=1, classes=(4,), countdown_s=0.2, gap_s=0.1, rest_every=0)
    s = Session(config=cfg)
    events = _drive(s, [(0, 60), (80, 110)], 200)  # still held when the prompt appears at frame 18
    takes = [e.take for e in events if e.kind == "take"]
    assert [(k.start, k.stop) for k in takes] == [(80, 110)]


def test_redo_flags_the_last_take_and_asks_for_it_again():
    cfg = SessionConfig(reps=1, classes=(1, 2), seed=1, countdown_s=0.1, gap_s=0.5, rest_every=0)
    s = Session(config=cfg)
    events = s.start(0.0)
    button = np.zeros(400, bool)
    button[20:50] = True
    button[150:180] = True
    button[250:280] = True
    for i in range(400):
        if i == 60:  # just after the first take, during the gap
            events += s.redo()
        events += s.step(i, i / 90.0, bool(button[i]))
    takes = [e.take for e in events if e.kind == "take"]
    assert [k.prompted for k in takes] == [s.plan[0], s.plan[0], s.plan[2]]
    assert takes[0].flags == SegmentFlag.REDO
    assert takes[1].flags == 0 and takes[2].flags == 0
    assert s.done and s.counts()[1:3].tolist() == [1, 1]


def test_device_lost_mid_take_flags_it_and_the_session_goes_on():
    cfg = SessionConfig(reps=1, classes=(5, 6), countdown_s=0.1, gap_s=0.1, rest_every=0)
    s = Session(config=cfg)
    ok = np.ones(400, bool)
    ok[40:100] = False
    tracked = np.ones(400, bool)
    tracked[260:265] = False
    events = _drive(s, [(20, 120), (150, 180), (250, 280), (330, 360)], 400, ok=ok, tracked=tracked)
    takes = [e.take for e in events if e.kind == "take"]
    assert (takes[0].start, takes[0].stop, takes[0].flags) == (20, 40, SegmentFlag.DEVICE_LOST)
    assert takes[1].prompted == takes[0].prompted and takes[1].flags == 0  # asked again, after the loss
    assert takes[2].flags == SegmentFlag.TRACKING_LOST
    assert takes[3].flags == 0
    assert any(e.kind == "lost" for e in events)
    assert s.done and s.good_takes == 2


def test_stop_while_held_keeps_an_incomplete_take():
    s = Session(config=SessionConfig(reps=1, classes=(3,), countdown_s=0.1, rest_every=0))
    s.start(0.0)
    events = []
    for i in range(40):
        events += s.step(i, i / 90, i >= 20)
    events += s.stop(40)
    takes = [e.take for e in events if e.kind == "take"]
    assert (takes[0].start, takes[0].stop, takes[0].flags) == (20, 40, SegmentFlag.INCOMPLETE)
    assert events[-1].kind == "done"


def test_rest_breaks():
    cfg = SessionConfig(reps=1, classes=(1, 2, 3), countdown_s=0.1, gap_s=0.1, rest_every=2, rest_s=2.0)
    s = Session(config=cfg)
    events = _drive(s, [(20, 50), (70, 100), (400, 430)], 500)
    kinds = [e.kind for e in events]
    assert kinds.count("rest") == 1
    prompt_frames = [e.frame for e in events if e.kind == "prompt"]
    assert prompt_frames[2] >= 100 + 2.0 * 90 - 1  # the third prompt waits for the break


@pytest.mark.parametrize("bad", [dict(name=""), dict(name="a b"), dict(height_m=3.0), dict(handedness="both"),
                                 dict(arm_length_m=2.0)])
def test_subject_is_validated(bad):
    with pytest.raises(SessionError):
        Subject(**{"name": "s01", **bad})


def test_config_is_validated():
    with pytest.raises(SessionError):
        SessionConfig(reps=0)
    with pytest.raises(SessionError):
        SessionConfig(min_press_s=2.0, max_press_s=1.0)
    with pytest.raises(SessionError):
        SessionConfig(classes=(0, 1))


@settings(max_examples=60, deadline=None)
@given(
    presses=st.lists(st.tuples(st.integers(1, 40), st.integers(1, 400)), min_size=0, max_size=40),
    losses=st.lists(st.tuples(st.integers(0, 3000), st.integers(1, 60)), max_size=3),
    seed=st.integers(0, 5),
)
def test_any_button_sequence_gives_a_valid_balanced_segment_table(presses, losses, seed):
    """Random gaps and press lengths, random device losses: the takes always make a valid table."""
    cfg = SessionConfig(reps=2, classes=(1, 4, 7), seed=seed, countdown_s=0.2, gap_s=0.1, rest_every=4, rest_s=0.3)
    s = Session(config=cfg)
    n = 3200
    button = np.zeros(n, bool)
    i = 0
    for gap, length in presses:
        i += gap
        button[i : i + length] = True
        i += length
    ok = np.ones(n, bool)
    for a, k in losses:
        ok[a : a + k] = False
    events = s.start(0.0)
    for f in range(n):
        events += s.step(f, f / 90.0, bool(button[f]), bool(ok[f]))
    events += s.stop(n)
    takes = [e.take for e in events if e.kind == "take"]
    seg = make_segments([(k.start, k.stop, k.label, k.prompted, k.flags) for k in takes])
    assert check_segments(seg, n) is None
    for k in takes:
        assert button[k.start] and ok[k.start]
        assert k.label == k.prompted  # no generator: the prompted class
        if not k.flags & (SegmentFlag.DEVICE_LOST | SegmentFlag.INCOMPLETE):
            assert not button[k.stop] or not ok[k.stop] or k.stop == n
    good = np.bincount([k.label for k in takes if k.good], minlength=9)
    assert good.max() <= 2
    if s.good_takes == 6:
        assert good[[1, 4, 7]].tolist() == [2, 2, 2]


def test_a_session_follows_a_replay_script():
    # three recorded takes: the second is never pressed in this replay, the third is a tap
    s = Session(config=SessionConfig(reps=3, classes=(1, 2)))
    s.follow([(0.5, 1.5, 4), (2.0, 3.0, 6), (3.5, 4.5, 2)])
    assert s.plan == [4, 6, 2] and s.total_takes == 3
    events = _drive(s, [(90, 120), (340, 345)], 500)
    prompts = [(e.frame, e.label) for e in events if e.kind == "prompt"]
    assert prompts == [(45, 4), (180, 6), (315, 2)]  # at each t_show, not after countdown and gaps
    assert [(k.start, k.stop, k.prompted) for k in s.takes] == [(90, 120, 4), (340, 345, 2)]
    assert s.takes[1].flags & SegmentFlag.TOO_SHORT and s.position == 3  # kept, never asked again
    assert s.redo() == [] and s.state == "gap"  # on until the replay ends
    with pytest.raises(SessionError, match="from its start"):
        s.follow([(0.0, 1.0, 1)])
