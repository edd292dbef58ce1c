"""Gap filling on hostile trajectories: NaN patterns, markers never seen, one frame, markers on
top of each other or on one line, huge coordinates, infinities, very low rates. Cleaning must end with a
report (or its one-line ``CleaningError``), fill only the gaps, never write NaN or infinity into
a gap it reports filled, and leave every recorded sample as it was.

``TOUCHE_FILL_FUZZ_CASES`` runs more random cases (``bench``-length runs: a few hundred)."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from collector.mocap.clean import CleaningError, clean
from collector.mocap.markers import Markers

CASES = int(os.environ.get("TOUCHE_FILL_FUZZ_CASES", "28"))
RAW = {"lowpass_hz": None, "target_rate": None, "spikes": False, "swaps": False, "up_axis": "Y", "units": "m"}


def _walk(rng: np.random.Generator, T: int, M: int) -> np.ndarray:
    """Markers on two rigid bodies turning and moving, plus a few loose ones (metres)."""
    t = np.arange(T)[:, None]
    P = np.zeros((T, M, 3))
    offsets = rng.normal(0.0, 0.08, (M, 3))
    body = rng.integers(0, 3, M)  # 2: loose
    centre = np.cumsum(rng.normal(0.0, 0.01, (T, 3)), axis=0) + np.array([0.0, 1.0, 0.0])
    for b in (0, 1):
        a = 0.05 * t[:, 0] * (b + 1) + rng.uniform(0, 6)
        c, s = np.cos(a), np.sin(a)
        R = np.zeros((T, 3, 3))
        R[:, 0, 0], R[:, 0, 2], R[:, 1, 1], R[:, 2, 0], R[:, 2, 2] = c, s, 1.0, -s, c
        idx = np.flatnonzero(body == b)
        P[:, idx] = np.einsum("tij,mj->tmi", R, offsets[idx]) + centre[:, None] + 0.3 * b
    loose = np.flatnonzero(body == 2)
    P[:, loose] = np.cumsum(rng.normal(0.0, 0.02, (T, len(loose), 3)), axis=0) + 1.0
    return P


def _hostile(rng: np.random.Generator, kind: int) -> tuple[np.ndarray, float]:
    T = int(rng.choice([1, 2, 3, 7, 40, 150]))
    M = int(rng.integers(1, 14))
    P = _walk(rng, T, M)
    rate = float(rng.choice([0.5, 1.0, 29.97, 100.0, 1000.0]))
    if kind == 0:  # random holes, some long
        P[rng.random((T, M)) < rng.uniform(0.05, 0.9)] = np.nan
    elif kind == 1:  # whole markers never recorded, the rest with gaps
        P[:, rng.random(M) < 0.5] = np.nan
        P[rng.random((T, M)) < 0.3] = np.nan
    elif kind == 2:  # every other frame, or one frame only, recorded
        P[:: int(rng.integers(2, 4))] = np.nan
    elif kind == 3:  # markers on top of each other, or on one line
        P[:] = P[:, :1] + (np.arange(M)[None, :, None] * np.array([0.01, 0.0, 0.0]) * rng.integers(0, 2))
        P[rng.random((T, M)) < 0.3] = np.nan
    elif kind == 4:  # frozen markers and huge coordinates
        P = P * float(rng.choice([1.0, 1e4])) + float(rng.choice([0.0, 1e5]))
        P[:, : M // 2] = P[:1, : M // 2]
        P[rng.random((T, M)) < 0.3] = np.nan
    elif kind == 5:  # everything missing but a scatter of samples
        P[rng.random((T, M)) < 0.97] = np.nan
    else:  # a damaged file's infinities and 1e38s among the samples
        P[rng.random((T, M)) < 0.2] = np.nan
        P[rng.random((T, M)) < 0.1, int(rng.integers(0, 3))] = float(rng.choice([np.inf, -np.inf, 3.4e38]))
    P[np.isnan(P).any(axis=-1)] = np.nan
    return P, rate


def _check(P: np.ndarray, rate: float) -> None:
    m = Markers(positions=P, labels=[f"M{i}" for i in range(P.shape[1])], rate=rate, units="m")
    try:
        out, report = clean(m, RAW)
    except CleaningError as e:
        assert "\n" not in str(e)
        return
    json.dumps(report, allow_nan=False, default=str)
    F = out.positions
    assert F.shape == P.shape
    rec = np.isfinite(P).all(axis=-1) & (np.abs(P) < 1e4).all(axis=-1)
    np.testing.assert_array_equal(F[rec], P[rec])  # recorded samples untouched
    assert np.isfinite(F[~np.isnan(F)]).all() and (np.abs(F[~np.isnan(F)]) < 1e5).all()
    assert report["units"].get("out_of_range", 0) == int((~rec & ~np.isnan(P).any(axis=-1)).sum())
    for i, label in enumerate(out.labels):
        for g in report["markers"][label].get("gap_fills", []):
            gap = F[g["start"] : g["stop"], i]
            if g["method"] is None:
                assert np.isnan(gap).all() and g["reason"]
            else:
                assert np.isfinite(gap).all(), (label, g)
                e = g["expected_error_m"]
                assert e is None or np.isfinite(e)


@pytest.mark.parametrize("kind", range(7))
def test_hostile_trajectories_are_filled_or_left_open_cleanly(kind):
    rng = np.random.default_rng(1000 + kind)
    for _ in range(CASES // 7 or 1):
        _check(*_hostile(rng, kind))


@pytest.mark.parametrize("T", [1, 2, 5])
def test_tiny_takes_with_every_marker_missing_somewhere(T):
    P = _walk(np.random.default_rng(T), T, 6)
    P[np.arange(T), np.arange(T) % 6] = np.nan
    _check(P, 100.0)
