"""Parity: the numpy quaternion product and slerp of augment._quat against scipy."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation, Slerp

from augment._quat import multiply, slerp_frames


def _same_rotation(a, b, atol=1e-9):
    # q and -q are the same rotation
    d = np.minimum(np.abs(a - b).max(axis=-1), np.abs(a + b).max(axis=-1))
    return np.all(d < atol)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 2), st.integers(1, 50))
def test_multiply_matches_scipy(seed, n):
    a = Rotation.random(n, random_state=seed)
    b = Rotation.random(n, random_state=seed + 1)
    assert _same_rotation(multiply(a.as_quat(), b.as_quat()), (a * b).as_quat())
    # a single rotation broadcast over many
    assert _same_rotation(multiply(a[0].as_quat(), b.as_quat()), (a[0] * b).as_quat())


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 40), st.integers(1, 80))
def test_slerp_matches_scipy(seed, n, m):
    rng = np.random.default_rng(seed)
    # include near-identical neighbours (the small-angle branch) and sign flips
    r = Rotation.random(n, random_state=seed)
    q = r.as_quat()
    q[::3] *= -1.0
    if n > 3:
        q[2] = q[1] + 1e-9
        q[2] /= np.linalg.norm(q[2])
    c = np.sort(rng.uniform(0, n - 1, m))
    c[0] = 0.0
    c[-1] = n - 1.0
    want = Slerp(np.arange(n, dtype=float), Rotation.from_quat(q))(c).as_quat()
    got = slerp_frames(q, c)
    assert _same_rotation(got, want, atol=1e-7)
    assert np.allclose(np.linalg.norm(got, axis=1), 1.0)


def test_slerp_at_integer_frames_returns_the_frames():
    q = Rotation.random(10, random_state=3).as_quat()
    assert _same_rotation(slerp_frames(q, np.arange(10.0)), q)
