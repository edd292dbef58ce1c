"""The virtual player's moves between strikes: fast, smooth, never pressed, never a strike."""

from __future__ import annotations

import numpy as np
import pytest

from collector.player_moves import MOVE_KINDS, NO_MOVES, MoveRanges, turn
from collector.sample import generate_stream
from collector.strike_stats import tip_in_view, velocity
from collector.virtual_player import VirtualPlayer

BUSY = MoveRanges(rate=(2.5, 2.5))  # a restless player: a move or more after nearly every strike


def _prompted(player: VirtualPlayer, n: int = 16, every_s: float = 2.5) -> None:
    for i in range(n):
        player.prompt(i % 8 + 1, 1.0 + i * every_s)


def _moves(player: VirtualPlayer):
    return [m for k in player.strikes for m in k.after]


def test_every_kind_of_move_is_made_and_none_is_pressed():
    vp = VirtualPlayer(seed=3, moves=BUSY)
    _prompted(vp, 40)
    moves = _moves(vp)
    assert {m.kind for m in moves} == set(MOVE_KINDS)
    t = np.arange(0.0, vp.busy_until + 1.0, 1 / 90)
    _, button = vp.evaluate(t)
    for m in moves:
        inside = (t >= m.t0) & (t < m.t_end)
        assert inside.any() and not button[inside].any(), m.kind
    # a strike winds up only when the moves before it are done
    for before, after in zip(vp.strikes, vp.strikes[1:]):
        assert after.t0 >= before.free_at


def test_moves_are_fast_but_smooth():
    s = generate_stream("vp", subject="vp", height_m=1.75, handedness="right", reps=2, seed=8, moves=BUSY)
    assert np.isfinite(s.right).all() and np.isfinite(s.left).all()
    for pose in (s.left, s.right):
        q = pose[:, 3:].astype(np.float64)
        assert np.all(np.einsum("ij,ij->i", q[1:], q[:-1]) > 0.9)  # no flips, no jumps
        assert np.linalg.norm(np.diff(pose[:, :3], axis=0), axis=1).max() * s.fps < 15.0  # as fast as the strikes at most
    y = np.zeros(s.n_frames, bool)
    for seg in s.segments:
        y[seg["start"]:seg["stop"]] = True
    tip_speed = np.linalg.norm(velocity(tip_in_view(s), s.fps, 0.03), axis=1)
    fast_none = np.mean(tip_speed[~y] > 3.0)
    calm = generate_stream("vp", subject="vp", height_m=1.75, handedness="right", reps=2, seed=8, moves=NO_MOVES)
    y0 = np.zeros(calm.n_frames, bool)
    for seg in calm.segments:
        y0[seg["start"]:seg["stop"]] = True
    calm_speed = np.linalg.norm(velocity(tip_in_view(calm), calm.fps, 0.03), axis=1)
    assert fast_none > 1.5 * np.mean(calm_speed[~y0] > 3.0)  # much more fast motion outside the strikes
    # standing (a lunge takes the eyes at most ~0.45 m down, as far as the real ones go), hands above the knees
    assert s.head[:, 1].min() > 0.936 * 1.75 - 0.45 and s.right[:, 1].min() > 0.2


def test_moves_leave_the_strikes_as_they_were():
    calm, busy = VirtualPlayer(seed=5, moves=NO_MOVES), VirtualPlayer(seed=5, moves=BUSY)
    _prompted(calm, 12, every_s=6.0)
    _prompted(busy, 12, every_s=6.0)
    assert not _moves(calm) and _moves(busy)
    for a, b in zip(calm.strikes, busy.strikes, strict=True):
        assert a.label == b.label and a.durations[:3] == b.durations[:3]
        assert np.allclose(a.S, b.S) and np.allclose(a.E, b.E)
    again = VirtualPlayer(seed=5, moves=BUSY)
    _prompted(again, 12, every_s=6.0)
    assert [(m.kind, m.t0) for m in _moves(again)] == [(m.kind, m.t0) for m in _moves(busy)]


def test_turn_goes_over_the_top_between_opposite_directions():
    u = np.array([[0.0, -0.6, -0.8]] * 5)
    v = np.array([0.0, 0.6, 0.8])
    d = turn(u, v, np.linspace(0.0, 1.0, 5))
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0)
    assert np.allclose(d[0], u[0]) and np.allclose(d[-1], v)
    assert abs(d[2] @ u[0]) < 1e-9 and d[2, 1] > 0.79  # halfway: square to both, as high as that goes


@pytest.mark.parametrize("bad", [{"rate": (1.0, 0.5)}, {"rate": (-1.0, 1.0)}, {"hold_s": (0.0, 3600.0)},
                                 {"speed": (0.0, 2.0)}, {"rate": (0.0, float("nan"))}, {"rate": (0, "1")}, {"weights": (1.0, 2.0)},
                                 {"weights": (0.0,) * len(MOVE_KINDS)}])
def test_bad_move_ranges_are_refused(bad):
    with pytest.raises(ValueError, match="move"):
        MoveRanges(**bad)


def test_turn_from_up_to_down_goes_through_the_front():
    """Opposite directions up and down: the blade turns through ahead (as a wind-up for a cut
    up lowers it in front), never through straight back, where a controller's roll is undefined."""
    u = np.array([[0.0, 1.0, 0.0]] * 5)
    d = turn(u, np.array([0.0, -1.0, 0.0]), np.linspace(0.0, 1.0, 5))
    assert np.allclose(d[2], [0.0, 0.0, -1.0]) and np.all(d[:, 2] <= 1e-9)


def test_turn_does_not_jump_when_its_start_moves_through_the_bend():
    """The bend towards ahead-and-up grows with the angle: a start that slides from 100 to 179
    degrees away from the end gives halfway directions that move a little from one to the next."""
    angles = np.radians(np.linspace(100.0, 179.0, 400))
    u = np.column_stack([np.sin(angles), np.zeros_like(angles), -np.cos(angles)])  # in the floor plane
    mid = turn(u, np.array([0.0, 0.0, -1.0]), np.full(len(u), 0.5))
    assert np.linalg.norm(np.diff(mid, axis=0), axis=1).max() < 0.02
