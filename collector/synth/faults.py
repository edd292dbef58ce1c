"""What a real optical studio does to marker data, injected with a record of every fault.

Applied to true marker trajectories (T, M, 3) in metres: occlusion gaps of varied lengths
(more on the hands and both blades, which the other arm and the opponent hide), label swaps
(the two markers of a segment's pair, or the two hands' markers on the shared grip), spikes
(one or two frames thrown off by a ghost reflection), then measurement noise on everything.
Spikes and swaps are placed where the markers involved (for a swap, every marker of the
segments involved) are seen, a few frames around, and never on top of each other, so a
cleaner can in principle find every one of them.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from collector.mocap.clean_gaps import find_gaps
from collector.synth.markerset import MarkerDef


@dataclass
class FaultConfig:
    noise_m: float = 0.0004  # measurement noise (standard deviation per axis)
    gaps_per_s: float = 0.03  # per marker on the trunk and legs
    exposed_gaps_per_s: float = 0.12  # per marker on the forearms, hands and blades
    gap_short: tuple[int, int] = (2, 10)  # frames at the capture rate
    gap_medium: tuple[int, int] = (11, 60)
    gap_long: tuple[int, int] = (61, 250)
    gap_mix: tuple[float, float, float] = (0.55, 0.30, 0.15)
    max_gap_share: float = 0.2  # no gap longer than this share of its take
    max_missing_share: float = 0.3  # no marker missing in more than this share of its take
    spikes_per_s: float = 0.08  # per take
    spike_m: tuple[float, float] = (0.03, 0.12)
    swaps_per_s: float = 0.04  # per take
    swap_frames: tuple[int, int] = (10, 80)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


EXPOSED = ("forearm", "hand", "sword", "opponent_sword")


def _exposed(m: MarkerDef) -> bool:
    return any(k in m.frame for k in EXPOSED)


def _swap_pairs(markers: list[MarkerDef]) -> list[tuple[int, int]]:
    """Pairs a labeller can confuse: each segment's symmetric pair, and the two hands' markers."""
    idx = {m.label: i for i, m in enumerate(markers)}
    pairs = []
    for m in markers:
        if m.label.endswith("_P"):
            other = m.label[:-2] + "_N"
            if other in idx:
                pairs.append((idx[m.label], idx[other]))
    for a, b in (("LHA_P", "RHA_P"), ("LHA_N", "RHA_N"), ("LHA_D", "RHA_D"), ("SWD_H1", "SWD_H2")):
        if a in idx and b in idx:
            pairs.append((idx[a], idx[b]))
    return pairs


def _seen(valid: np.ndarray, cols: list[int], a: int, b: int) -> bool:
    a, b = max(0, a), min(valid.shape[0], b)
    return bool(valid[a:b][:, cols].all())


def _place_gaps(valid: np.ndarray, markers: list[MarkerDef], seconds: float, rng: np.random.Generator,
                cfg: FaultConfig) -> list[list]:
    """Clears ``valid`` (T, M) over occlusion gaps; returns them as [label, start, stop]."""
    T = valid.shape[0]
    for k, m in enumerate(markers):
        lam = (cfg.exposed_gaps_per_s if _exposed(m) else cfg.gaps_per_s) * seconds
        for _ in range(int(rng.poisson(lam))):
            kind = rng.choice(3, p=np.array(cfg.gap_mix) / sum(cfg.gap_mix))
            lo, hi = (cfg.gap_short, cfg.gap_medium, cfg.gap_long)[int(kind)]
            length = int(np.exp(rng.uniform(np.log(lo), np.log(hi + 1))))
            if length > cfg.max_gap_share * T:
                continue  # a marker lost for most of a short take is a different problem
            s = int(rng.integers(0, T - length))
            if (~valid[:, k]).sum() + length > cfg.max_missing_share * T:
                continue
            valid[s : s + length, k] = False
    return [[m.label, int(s), int(e)] for k, m in enumerate(markers) for s, e in find_gaps(~valid[:, k])]


def _place_swaps(out: np.ndarray, valid: np.ndarray, busy: np.ndarray, markers: list[MarkerDef], seconds: float,
                 rng: np.random.Generator, cfg: FaultConfig) -> list[list]:
    """Swaps pairs' labels in ``out`` where their segments are seen; returns [label, label, start, stop]."""
    T = out.shape[0]
    swaps: list[list] = []
    pairs = _swap_pairs(markers)
    for _ in range(int(rng.poisson(cfg.swaps_per_s * seconds))):
        for _try in range(20):
            i, j = pairs[int(rng.integers(len(pairs)))]
            n = int(rng.integers(cfg.swap_frames[0], cfg.swap_frames[1] + 1))
            if n >= T - 20:
                break
            s = int(rng.integers(10, T - n - 10))
            # the segments involved must be seen (a hidden segment hides the swap) and untouched
            mates = [k for k, m in enumerate(markers) if m.frame in (markers[i].frame, markers[j].frame)]
            if _seen(valid, mates, s - 8, s + n + 8) and not busy[s - 8 : s + n + 8][:, mates].any():
                out[s : s + n, [i, j]] = out[s : s + n, [j, i]]
                busy[s - 8 : s + n + 8, mates] = True
                swaps.append([markers[i].label, markers[j].label, s, s + n])
                break
    return swaps


def _place_spikes(out: np.ndarray, valid: np.ndarray, busy: np.ndarray, markers: list[MarkerDef], seconds: float,
                  rng: np.random.Generator, cfg: FaultConfig) -> list[list]:
    """Throws seen markers off for one or two frames in ``out``; returns [label, frame] per frame."""
    T, M = out.shape[:2]
    spikes: list[list] = []
    for _ in range(int(rng.poisson(cfg.spikes_per_s * seconds))):
        for _try in range(20):
            k = int(rng.integers(M))
            n = int(rng.integers(1, 3))
            s = int(rng.integers(10, T - 10))
            if _seen(valid, [k], s - 6, s + n + 6) and not busy[s - 6 : s + n + 6, k].any():
                d = rng.normal(size=3)
                d *= rng.uniform(*cfg.spike_m) / np.linalg.norm(d)
                out[s : s + n, k] += d
                busy[s - 6 : s + n + 6, k] = True
                spikes.extend([markers[k].label, f] for f in range(s, s + n))
                break
    return spikes


def inject(
    P: np.ndarray, markers: list[MarkerDef], rate: float, rng: np.random.Generator, cfg: FaultConfig | None = None
):
    """(positions with faults and NaN gaps, record of the faults with short labels and frames)."""
    cfg = cfg or FaultConfig()
    T, M = P.shape[:2]
    out = P.copy()
    seconds = T / rate
    valid = np.ones((T, M), dtype=bool)
    gaps = _place_gaps(valid, markers, seconds, rng, cfg)
    busy = np.zeros((T, M), dtype=bool)  # frames already used by a spike or a swap (with margin)
    swaps = _place_swaps(out, valid, busy, markers, seconds, rng, cfg)
    spikes = _place_spikes(out, valid, busy, markers, seconds, rng, cfg)
    out += rng.normal(0.0, cfg.noise_m, size=out.shape)
    out[~valid] = np.nan
    record = {
        "rate": rate,
        "frames": T,
        "noise_m": cfg.noise_m,
        "gaps": sorted(gaps, key=lambda g: (g[1], g[0])),
        "spikes": sorted(spikes, key=lambda s: (s[1], s[0])),
        "swaps": sorted(swaps, key=lambda s: (s[2], s[0])),
    }
    return out, record
