"""Helpers shared by the perturbations: drawing from config ranges, rounding, sinusoids."""

from __future__ import annotations

from typing import Any

import numpy as np

from augment.config import default_config

DIGITS = 5  # drawn values are rounded before use, so the recorded parameters reproduce the copy


def section(name: str, cfg: dict[str, Any] | None) -> dict[str, Any]:
    """The config section ``name``: ``cfg`` over the defaults (``cfg`` may be partial)."""
    out = dict(default_config()[name])
    if cfg:
        out.update(cfg)
    return out


def uniform(rng: np.random.Generator, bounds, size=None):
    lo, hi = float(bounds[0]), float(bounds[1])
    x = rng.uniform(lo, hi, size) if hi > lo else np.full(size, lo) if size is not None else lo
    return np.round(x, DIGITS)


def rounded(x) -> Any:
    """JSON-ready rounded value (float or nested lists)."""
    a = np.round(np.asarray(x, dtype=np.float64), DIGITS)
    return a.tolist() if a.ndim else float(a)


def sinusoids(u: np.ndarray, amp: np.ndarray, hz: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Σ_c amp[c] · sin(2π hz[c] u + phase[c]) for each sample of ``u``.

    ``u`` (N,); ``amp`` and ``phase`` (C,) or (C, D) with ``hz`` (C,); returns (N,) or (N, D).
    """
    amp, hz, phase = np.asarray(amp, np.float64), np.asarray(hz, np.float64), np.asarray(phase, np.float64)
    if amp.size == 0:
        return np.zeros((u.shape[0],) + amp.shape[1:])
    arg = 2.0 * np.pi * u[:, None] * hz[None, :]  # (N, C)
    if amp.ndim == 1:
        return np.sum(amp[None, :] * np.sin(arg + phase[None, :]), axis=1)
    return np.einsum("cd,ncd->nd", amp, np.sin(arg[:, :, None] + phase[None, :, :]))
