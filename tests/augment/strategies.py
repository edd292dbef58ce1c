"""Hypothesis strategies shared by the augment tests: random streams and parameters."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from augment.testing import random_stream


@st.composite
def streams(draw, min_frames: int = 2, max_frames: int = 300, jitter: bool | None = None):
    n = draw(st.integers(min_frames, max_frames))
    m = draw(st.integers(0, max(0, n // 4)))
    seed = draw(st.integers(0, 2**32 - 1))
    j = draw(st.booleans()) if jitter is None else jitter
    return random_stream(np.random.default_rng(seed), n, m, name=f"s{seed}", jitter=j)


def floats(lo: float, hi: float):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def vectors(lo: float, hi: float, n: int = 3):
    return st.lists(floats(lo, hi), min_size=n, max_size=n)


def wobbles(max_amp: float = 0.2, max_components: int = 3):
    """Log-rate sinusoids; with factors up to 2 the rate stays below 2 e^0.6 = 3.6."""
    return st.lists(st.tuples(floats(0.0, max_amp), floats(0.0, 3.0), floats(0.0, 6.3)), max_size=max_components)


def trajectories(max_amp: float = 0.1, max_components: int = 3):
    return st.integers(0, max_components).flatmap(
        lambda c: st.fixed_dictionaries(
            {
                "amp_m": st.lists(vectors(0.0, max_amp), min_size=c, max_size=c),
                "hz": st.lists(floats(0.0, 3.0), min_size=c, max_size=c),
                "phase": st.lists(vectors(0.0, 6.3), min_size=c, max_size=c),
            }
        )
    )


def snapshot(stream) -> dict:
    """Copies of every array of a stream, to check later that nothing was mutated."""
    keys = ("t", "head", "left", "right", "tracked", "button", "label", "progress", "segments")
    return {k: getattr(stream, k).copy() for k in keys}


def unchanged(stream, snap: dict) -> bool:
    return all(np.array_equal(getattr(stream, k), v) for k, v in snap.items())
