"""Scoring import + cleaning against the synthetic studio's ground truth.

For one take: the true markers (recomputed from the ground-truth clip and the take's
placement), the faulty markers as written, and the cleaned markers at the source rate with
their report. Gap filling is scored per method on the samples that method filled, against
plain linear interpolation of the same samples; spikes and swaps by the share of injected
ones the report names.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from collector.mocap.clean_gaps import find_gaps
from collector.mocap.markers import Markers
from collector.synth.studio import true_markers
from touche.data import MocapClip
from touche.skeleton import Skeleton


def truth_in_room(clip: MocapClip, skeleton: Skeleton, rate: float, place: dict[str, Any]) -> np.ndarray:
    """(T, M, 3) true markers in the room, metres, Y up (what cleaning turns the take into)."""
    P = true_markers(clip, skeleton, rate)
    r = Rotation.from_rotvec([0.0, place["yaw_rad"], 0.0])
    return r.apply(P.reshape(-1, 3)).reshape(P.shape) + np.array(place["offset_m"])


def linear_fill(raw: np.ndarray, m: int, s: int, e: int) -> np.ndarray | None:
    """Linear interpolation over [s, e) between the nearest valid samples around the gap."""
    valid = ~np.isnan(raw[:, m, 0])
    before = np.flatnonzero(valid[:s])
    after = np.flatnonzero(valid[e:]) + e
    if len(before) == 0 or len(after) == 0:
        return None
    t0, t1 = before[-1], after[0]
    w = ((np.arange(s, e) - t0) / (t1 - t0))[:, None]
    return raw[t0, m] * (1 - w) + raw[t1, m] * w


def score_take(
    truth: np.ndarray, raw: Markers, cleaned: Markers, report: dict[str, Any], record: dict[str, Any]
) -> dict[str, Any]:
    """Errors and counts for one take. ``raw`` and ``cleaned`` in metres, Y up, source rate."""
    labels = list(cleaned.short_labels)
    raw_p = raw.positions
    # the gaps the cleaner met (occlusions and removed spikes) as it saw them, before filling
    sq: dict[str, list[float]] = {}
    sq_lin: dict[str, list[float]] = {}
    for lab, v in report["markers"].items():
        m = labels.index(lab.split(":", 1)[-1])
        seen = raw_p.copy()
        for f in v["spikes"]:
            seen[f, m] = np.nan
        for s, e, method in v.get("fills", []):
            err = np.sum((cleaned.positions[s:e, m] - truth[s:e, m]) ** 2, axis=-1)
            sq.setdefault(method, []).extend(err.tolist())
            lin = linear_fill(seen, m, s, e)
            if lin is not None:
                sq_lin.setdefault(method, []).extend(np.sum((lin - truth[s:e, m]) ** 2, axis=-1).tolist())
    rmse = {k: float(np.sqrt(np.mean(v))) for k, v in sq.items() if v}
    rmse_lin = {k: float(np.sqrt(np.mean(v))) for k, v in sq_lin.items() if v}
    n_filled = {k: len(v) for k, v in sq.items()}
    found_spikes = {(lab.split(":", 1)[-1], f) for lab, v in report["markers"].items() for f in v["spikes"]}
    inj_spikes = {(lab, f) for lab, f in record["spikes"]}
    found_swaps = [(s["a"].split(":", 1)[-1], s["b"].split(":", 1)[-1], s["start"], s["stop"]) for s in report["swaps"]]
    hit_swaps = 0
    for a, b, s, e in record["swaps"]:
        for fa, fb, fs, fe in found_swaps:
            if {a, b} == {fa, fb} and min(e, fe) - max(s, fs) >= 0.5 * (e - s):
                hit_swaps += 1
                break
    valid_after = ~np.isnan(cleaned.positions[..., 0])
    err_all = np.linalg.norm(cleaned.positions - truth, axis=-1)[valid_after]
    left = sum(len(find_gaps(~valid_after[:, m])) for m in range(valid_after.shape[1]))
    return {
        "filled_samples": n_filled,
        "rmse_m": rmse,
        "rmse_linear_m": rmse_lin,
        "sq": sq,
        "sq_linear": sq_lin,
        "spikes_injected": len(inj_spikes),
        "spikes_found": len(inj_spikes & found_spikes),
        "spikes_false": len(found_spikes - inj_spikes),
        "swaps_injected": len(record["swaps"]),
        "swaps_found": hit_swaps,
        "swaps_reported": len(found_swaps),
        "marker_rmse_m": float(np.sqrt(np.mean(err_all**2))) if err_all.size else float("nan"),
        "gaps_left": left,
        "samples_left": int((~valid_after).sum()),
    }
