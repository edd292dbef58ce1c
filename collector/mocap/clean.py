"""The cleaning pipeline: ``clean(markers, config) -> (cleaned Markers, report)``.

Steps, in this order, each optional (``CleanConfig``) and each recorded in the report:

1. ``units``: to metres, and the source's up axis turned to +Y (smallest rotation: Vicon's
   Z-up becomes (x, y, z) -> (x, z, -y)).
2. ``labels``: whitespace trimmed, inner spaces to ``_``, Vicon's unlabelled ``*N``
   trajectories dropped, renames applied, optional subject prefix stripped, duplicates made
   unique.
3. ``swaps``: label swaps inside (and between) rigid marker clusters, found from their
   rigid distances and swapped back (``clean_faults.find_swaps``). Clusters are given
   (``clusters``: lists of labels, one per segment) or found from rigid distances.
4. ``spikes``: samples with implausible acceleration or speed removed (they become gaps and
   are filled by the next step when it can).
5. ``gaps``: each gap filled by the candidate with the lowest expected error, measured by
   cutting known stretches of the same marker (``clean_fill``): ``rigid`` (Kabsch from three
   or more donors chosen for the gap), ``pattern`` (a correlated donor), ``spline`` (short
   gaps, a GCV smoothing spline), ``two_markers`` (the two partners of a three-marker segment,
   the roll read at both ends), ``low_rank`` (a regression on the markers around); the best is
   averaged with the low-rank fill by their expected errors. A gap that nothing covers, or that
   no method fills better than a straight line, stays NaN and is reported with the reason.
6. ``filter``: zero-lag Butterworth low-pass (``scipy.signal.sosfiltfilt``) on each run of
   valid samples. ``filter_order`` is the **total** order of the zero-lag filter: it runs
   forwards and backwards at half that order per pass, and ``lowpass_hz`` is corrected so the
   whole filter is -3 dB there (Winter's correction for two passes).
7. ``resample``: to ``target_rate`` (30 fps) by cubic splines over each run of valid samples
   (rotations, where a caller has them, by ``resample_rotations``: slerp).

Frame numbers in the report are rows of the source (before resampling), 0-based.
"""

from __future__ import annotations

import dataclasses
import json
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.signal import butter, sosfiltfilt
from scipy.spatial.transform import Rotation, Slerp

from collector.mocap.clean_faults import apply_swaps, find_clusters, find_spikes, find_swaps
from collector.mocap.clean_fill import PREFERENCE, FillOptions, fill_gaps
from collector.mocap.clean_gaps import runs_per_column
from collector.mocap.markers import UNIT_SCALE_TO_M, Markers
from touche import ToucheError
from touche.runtime.settings import from_dict

FILL_METHODS = PREFERENCE  # rigid, pattern, spline, two_markers, low_rank
MAX_COORD_M = 1e4  # a coordinate beyond 10 km is a damaged sample, whatever the capture volume


class CleaningError(ToucheError):
    """A cleaning configuration or input that cannot be used."""


@dataclass
class CleanConfig:
    """Every step of the pipeline, each one optional. Lengths in metres, gaps in source frames."""

    # 1. units and axes
    units: str | None = None  # override the file's units ("mm", "cm", "m")
    up_axis: str = "Z"  # the source's up axis: "Z" (Vicon), "Y" (already Y up), "-Z", "X", ...
    # 2. labels
    normalise_labels: bool = True
    strip_subject: bool = False
    drop_unlabelled: bool = True
    rename: dict[str, str] = field(default_factory=dict)
    # 3. label swaps
    swaps: bool = True
    clusters: list[list[str]] | None = None  # None: found from rigid distances
    rigid_tolerance: float = 0.015  # metres a rigid distance may break before a swap is suspected
    cluster_tolerance: float = 0.006  # metres a distance may stray to count as rigid (finding clusters)
    cluster_max_size_m: float = 1.3  # no rigid partners further apart than this (a blade is ~1 m)
    # 4. spikes
    spikes: bool = True
    max_speed: float = 25.0  # m/s
    max_accel: float = 400.0  # m/s^2 (about 40 g) for a one-frame excursion from the local trend
    # 5. gaps
    fill: tuple[str, ...] = FILL_METHODS
    spline_max_gap: int = 10
    spline_min_context: int = 5  # Nexus: at least 5 valid frames on each side
    spline_kind: str = "gcv"  # "gcv": cubic smoothing spline, GCV-chosen (Woltring's idea); "quintic": interpolating
    rigid_min_markers: int = 3
    rigid_max_donors: int = 6
    rigid_partners: bool = True  # given clusters: donors from any marker when the cluster has too few
    rigid_max_gap: int | None = None
    pattern_max_gap: int = 50  # translation-only: good for short gaps, poor once the segment turns
    donors: dict[str, str] = field(default_factory=dict)  # marker -> donor for pattern fill
    two_markers_max_offset: float = 0.06  # two-donor fill only for markers this close to the donors' line
    low_rank_donors: int = 8  # markers a low-rank (regression) fill learns from
    low_rank_alpha: float = 0.01  # its ridge weight, relative to the inputs' mean variance
    # 6. low-pass filter
    lowpass_hz: float | None = 10.0
    filter_order: int = 4  # total order of the zero-lag filter (2 per pass)
    # 7. resampling
    target_rate: float | None = 30.0

    def __post_init__(self) -> None:
        self.fill = tuple(self.fill)
        bad = [m for m in self.fill if m not in FILL_METHODS]
        if bad:
            raise CleaningError(f"unknown gap-fill method {bad[0]!r}; methods are {', '.join(FILL_METHODS)}")
        if self.spline_kind not in ("gcv", "quintic"):
            raise CleaningError(f"spline_kind must be 'gcv' or 'quintic', not {self.spline_kind!r}")
        if self.units is not None and self.units not in UNIT_SCALE_TO_M:
            raise CleaningError(f"unknown units {self.units!r}; expected one of {', '.join(UNIT_SCALE_TO_M)}")
        if not re.fullmatch(r"[+-]?[XYZxyz]", self.up_axis):
            raise CleaningError(f"up_axis must be X, Y or Z with an optional sign, not {self.up_axis!r}")
        if self.filter_order < 2 or self.filter_order % 2:
            raise CleaningError(
                f"filter_order is the total order of a zero-lag filter: an even number >= 2, not {self.filter_order}"
            )
        if self.target_rate is not None and not self.target_rate > 0:
            raise CleaningError(f"target_rate must be positive, not {self.target_rate}")

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "cleaning config") -> CleanConfig:
        return from_dict(cls, data, "option", CleaningError, where=where)

    @classmethod
    def from_file(cls, path: str | Path) -> CleanConfig:
        """Read a JSON or TOML file (a ``[clean]`` table in TOML is used when present)."""
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
            data = tomllib.loads(text) if p.suffix.lower() == ".toml" else json.loads(text)
        except (OSError, ValueError) as e:
            raise CleaningError(f"{p}: cannot read cleaning config: {e}") from None
        if isinstance(data, dict) and isinstance(data.get("clean"), dict):
            data = data["clean"]
        if not isinstance(data, dict):
            raise CleaningError(f"{p}: a cleaning config is a table of options")
        return cls.from_dict(data, str(p))

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["fill"] = list(self.fill)
        return d


# --- 1. units and axes -------------------------------------------------------------------------
def up_to_y(up_axis: str) -> np.ndarray:
    """(3, 3) smallest rotation taking the source's up axis to +Y."""
    sign = -1.0 if up_axis.startswith("-") else 1.0
    src = np.zeros(3)
    src["xyz".index(up_axis.lstrip("+-").lower())] = sign
    y = np.array([0.0, 1.0, 0.0])
    if np.allclose(src, y):
        return np.eye(3)
    if np.allclose(src, -y):
        return np.diag([1.0, -1.0, -1.0])  # half turn about X
    axis = np.cross(src, y)
    return Rotation.from_rotvec(axis / np.linalg.norm(axis) * np.arccos(np.clip(src @ y, -1, 1))).as_matrix()


# --- 2. labels ---------------------------------------------------------------------------------
def normalise_labels(
    labels: tuple[str, ...], cfg: CleanConfig
) -> tuple[list[str], list[int], dict[str, str], list[str]]:
    """(new labels, kept indices, renamed {old: new}, dropped labels)."""
    out, keep, renamed, dropped = [], [], {}, []
    seen: dict[str, int] = {}
    for i, lab in enumerate(labels):
        new = lab
        if cfg.normalise_labels:
            new = re.sub(r"\s+", "_", lab.strip())
            if cfg.drop_unlabelled and (not new or new.startswith("*") or new.split(":")[-1].startswith("*")):
                dropped.append(lab)
                continue
        short = new.split(":", 1)[1] if ":" in new else new
        if new in cfg.rename:
            new = cfg.rename[new]
        elif short in cfg.rename:
            new = (new.split(":", 1)[0] + ":" if ":" in new else "") + cfg.rename[short]
        if cfg.strip_subject and ":" in new:
            new = new.split(":", 1)[1]
        if new in seen:
            seen[new] += 1
            new = f"{new}_{seen[new]}"
        else:
            seen[new] = 1
        if new != lab:
            renamed[lab] = new
        out.append(new)
        keep.append(i)
    return out, keep, renamed, dropped


def _resolve(labels: list[str], name: str) -> int | None:
    if name in labels:
        return labels.index(name)
    short = [lab.split(":", 1)[1] if ":" in lab else lab for lab in labels]
    return short.index(name) if short.count(name) == 1 else None


# --- 6. filter ---------------------------------------------------------------------------------
def lowpass(P: np.ndarray, rate: float, cutoff_hz: float, total_order: int) -> int:
    """Zero-lag Butterworth over each valid run of each marker (in place); returns runs filtered.

    ``total_order`` is the order of the whole forward-backward filter; each pass has half of
    it. The cutoff is corrected so the two passes together are -3 dB at ``cutoff_hz``.
    """
    n_pass = total_order // 2
    correction = (2 ** (1 / 2) - 1) ** (1 / (2 * n_pass))
    wn = cutoff_hz / correction / (rate / 2)
    if wn >= 1.0:
        return 0
    sos = butter(n_pass, wn, output="sos")
    padlen = 3 * (2 * len(sos) + 1)
    done = 0
    for (s, e), ms in valid_runs(P).items():
        if e - s > padlen:  # every marker with this run at once
            P[s:e, ms] = sosfiltfilt(sos, P[s:e, ms], axis=0)
            done += len(ms)
    return done


def valid_runs(P: np.ndarray) -> dict[tuple[int, int], list[int]]:
    """Runs of valid samples ``(start, stop)`` -> the markers that have that run (after filling,
    most markers share one: the whole take), so filters and splines go in one call per run."""
    runs: dict[tuple[int, int], list[int]] = {}
    for m, marker_runs in enumerate(runs_per_column(~np.isnan(P[..., 0]))):
        for run in marker_runs:
            runs.setdefault(run, []).append(m)
    return runs


# --- 7. resampling -----------------------------------------------------------------------------
def resample_positions(P: np.ndarray, rate_in: float, rate_out: float) -> np.ndarray:
    """(T', M, 3) at ``rate_out`` over the same time span; NaN where the source has gaps."""
    T = P.shape[0]
    n_out = int(np.floor((T - 1) * rate_out / rate_in + 1e-9)) + 1 if T else 0
    t_out = np.arange(n_out) / rate_out
    out = np.full((n_out, P.shape[1], 3), np.nan)
    for (s, e), ms in valid_runs(P).items():
        t0, t1 = s / rate_in, (e - 1) / rate_in
        sel = np.flatnonzero((t_out >= t0 - 1e-9) & (t_out <= t1 + 1e-9))
        if not sel.size:
            continue
        t_src = np.arange(s, e) / rate_in
        if e - s >= 4:
            out[sel[:, None], ms] = CubicSpline(t_src, P[s:e, ms], axis=0)(t_out[sel])
        else:
            for m in ms:
                for k in range(3):
                    out[sel, m, k] = np.interp(t_out[sel], t_src, P[s:e, m, k])
    return out


def resample_rotations(q: np.ndarray, rate_in: float, rate_out: float) -> np.ndarray:
    """(T', ..., 4) quaternions (x, y, z, w) at ``rate_out`` by slerp, per trailing element."""
    q = np.asarray(q, dtype=np.float64)
    T = q.shape[0]
    n_out = int(np.floor((T - 1) * rate_out / rate_in + 1e-9)) + 1
    t_in = np.arange(T) / rate_in
    t_out = np.clip(np.arange(n_out) / rate_out, 0, t_in[-1])
    flat = q.reshape(T, -1, 4)
    out = np.empty((n_out, flat.shape[1], 4))
    for j in range(flat.shape[1]):
        out[:, j] = Slerp(t_in, Rotation.from_quat(flat[:, j]))(t_out).as_quat()
    return out.reshape((n_out,) + q.shape[1:])


def resample_clip(clip: Any, fps: float) -> Any:
    """A ``MocapClip`` at ``fps``: positions by cubic splines, rotations by slerp."""
    if abs(clip.fps - fps) < 1e-9:
        return clip
    n_j = clip.joint_pos.shape[1]
    pos = resample_positions(np.concatenate([clip.joint_pos, clip.sword, clip.opponent_sword], axis=1), clip.fps, fps)
    rot = resample_rotations(clip.joint_rot, clip.fps, fps)
    n = pos.shape[0]
    return clip.replace(
        t=np.arange(n) / fps,
        joint_pos=pos[:, :n_j],
        joint_rot=rot,
        sword=pos[:, n_j : n_j + 2],
        opponent_sword=pos[:, n_j + 2 :],
        fps=fps,
    )


# --- the pipeline ------------------------------------------------------------------------------
def clean(markers: Markers, config: CleanConfig | dict | None = None) -> tuple[Markers, dict[str, Any]]:
    """Clean one take. Returns the cleaned markers (metres, Y up) and the cleaning report."""
    cfg = config if isinstance(config, CleanConfig) else CleanConfig.from_dict(config or {})
    steps: list[str] = []
    report: dict[str, Any] = {"source": markers.source, "config": cfg.to_dict()}
    P, res = _to_metres_y_up(markers, cfg, report, steps)
    # 2. labels
    labels, keep, renamed, dropped = normalise_labels(markers.labels, cfg)
    P, res = P[:, keep], res[:, keep]
    subjects = tuple(markers.subjects[i] for i in keep)
    report["labels"] = {"renamed": renamed, "dropped": dropped}
    steps.append("labels")
    T, rate = P.shape[0], markers.rate
    per = _marker_entries(labels, np.isnan(P[..., 0]))
    clusters = _clusters(P, labels, cfg, report)
    swaps = _swaps(P, res, labels, clusters, per, cfg, steps)
    report["swaps"] = [{"a": labels[s["a"]], "b": labels[s["b"]], "start": s["start"], "stop": s["stop"]} for s in swaps]
    spike_mask = _spikes(P, res, rate, labels, per, cfg, steps)
    if cfg.fill:
        _gaps(P, res, labels, rate, {i: c for c in clusters for i in c}, per, cfg)
        steps.append("gaps")
    _after_filling(P, res, labels, spike_mask, per)
    if cfg.lowpass_hz:
        runs = lowpass(P, rate, cfg.lowpass_hz, cfg.filter_order)
        report["filter"] = {
            "type": "butterworth zero-lag (sosfiltfilt)",
            "cutoff_hz": cfg.lowpass_hz,
            "total_order": cfg.filter_order,
            "order_per_pass": cfg.filter_order // 2,
            "runs_filtered": runs,
            "applied": runs > 0,
        }
        steps.append("filter")
    P, res, model_outputs, rate_out = _resample(P, res, markers, cfg, steps)
    report["resample"] = {
        "rate_in": rate,
        "rate_out": rate_out,
        "frames_in": T,
        "frames_out": int(P.shape[0]),
        "upsampled": rate_out > rate,
    }
    report["steps"] = steps
    report["markers"] = per
    report["summary"] = _summary(per, labels, T, rate, rate_out, P.shape[0], swaps, dropped)
    cleaned = markers.replace(
        positions=P,
        labels=tuple(labels),
        subjects=subjects,
        residuals=res,
        units="m",
        rate=rate_out,
        model_outputs=model_outputs,
        meta={**markers.meta, "cleaned": True, "up_axis_in": cfg.up_axis},
    )
    return cleaned, report


def _to_metres_y_up(markers: Markers, cfg: CleanConfig, report: dict, steps: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """1. units and axes: positions in metres, Y up; a negative residual is a gap."""
    units = cfg.units or markers.units
    R_up = up_to_y(cfg.up_axis)
    with np.errstate(over="ignore", invalid="ignore"):
        P = np.array(markers.positions, dtype=np.float64) * UNIT_SCALE_TO_M[units]
        # a damaged file's infinities and 1e38s are no position: gaps, not overflows downstream
        absurd = ~(np.abs(P) <= MAX_COORD_M).all(axis=-1) & ~np.isnan(P).any(axis=-1)
    res = np.array(markers.residuals, dtype=np.float64)
    res[absurd] = -1.0
    P[res < 0] = np.nan  # a negative residual is a gap, whatever XYZ says
    P = P @ R_up.T
    report["units"] = {"from": units, "to": "m", "up_axis": cfg.up_axis, "to_y_up": R_up.round(6).tolist()}
    if absurd.any():
        report["units"]["out_of_range"] = int(absurd.sum())  # samples dropped: not finite, or beyond MAX_COORD_M
    steps.append("units")
    return P, res


def _marker_entries(labels: list[str], missing: np.ndarray) -> dict[str, dict[str, Any]]:
    per: dict[str, dict[str, Any]] = {}
    for m, (lab, gaps) in enumerate(zip(labels, runs_per_column(missing))):
        per[lab] = {
            "gaps": len(gaps),
            "longest_gap": max((e - s for s, e in gaps), default=0),
            "missing": int(missing[:, m].sum()),
            "spikes": [],
            "swaps": [],
            "filled": {k: 0 for k in FILL_METHODS},
            "fills": [],
            "gap_fills": [],
        }
    return per


def _clusters(P: np.ndarray, labels: list[str], cfg: CleanConfig, report: dict) -> list[list[int]]:
    """Rigid clusters (for swaps, and given ones for rigid donors): from the config or found."""
    if cfg.clusters is not None:
        clusters = []
        for group in cfg.clusters:
            idx = [_resolve(labels, name) for name in group]
            clusters.append([i for i in idx if i is not None])
        clusters = [c for c in clusters if len(c) >= 2]
        report["clusters_from"] = "config"
    else:
        clusters = find_clusters(P, cfg.cluster_tolerance, cfg.cluster_max_size_m) if P.shape[1] >= 3 else []
        report["clusters_from"] = "rigid distances"
    report["clusters"] = [[labels[i] for i in c] for c in clusters]
    return clusters


def _swaps(P, res, labels, clusters, per, cfg: CleanConfig, steps: list[str]) -> list[dict]:
    """3. label swaps found and swapped back (in place)."""
    if not (cfg.swaps and clusters):
        return []
    swaps = find_swaps(P, clusters, cfg.rigid_tolerance)
    apply_swaps(P, res, swaps)
    for s in swaps:
        a, b = labels[s["a"]], labels[s["b"]]
        per[a]["swaps"].append([s["start"], s["stop"], b])
        per[b]["swaps"].append([s["start"], s["stop"], a])
    steps.append("swaps")
    return swaps


def _spikes(P, res, rate, labels, per, cfg: CleanConfig, steps: list[str]) -> np.ndarray:
    """4. spikes removed (they become gaps); returns the (T, M) mask of removed samples."""
    spike_mask = np.zeros(P.shape[:2], dtype=bool)
    if cfg.spikes:
        for m, frames in find_spikes(P, rate, cfg.max_speed, cfg.max_accel).items():
            spike_mask[frames, m] = True
            per[labels[m]]["spikes"] = frames
        P[spike_mask] = np.nan
        res[spike_mask] = -1.0
        steps.append("spikes")
    return spike_mask


def _gaps(P, res, labels, rate, cluster_of, per, cfg: CleanConfig) -> None:
    """5. every gap filled or reported (``clean_fill``)."""
    for g in fill_gaps(P, _fill_options(cfg, labels, rate, cluster_of)):
        entry = per[labels[g.marker]]
        entry["gap_fills"].append(g.to_report(labels))
        if g.method is not None:
            entry["filled"][g.method] += g.stop - g.start
            entry["fills"].append([g.start, g.stop, g.method])
            res[g.start : g.stop, g.marker] = 0.0  # C3D: residual 0 = interpolated


def _after_filling(P, res, labels, spike_mask, per) -> None:
    missing = np.isnan(P[..., 0])
    res[missing] = -1.0
    for m, (lab, left) in enumerate(zip(labels, runs_per_column(missing))):
        per[lab]["missing_after"] = int(missing[:, m].sum())
        per[lab]["gaps_left"] = [[s, e] for s, e in left]
        per[lab]["spikes_fixed"] = int((spike_mask[:, m] & ~missing[:, m]).sum()) if per[lab]["spikes"] else 0


def _resample(P, res, markers: Markers, cfg: CleanConfig, steps: list[str]):
    """7. to the target rate: positions by splines, residuals from the nearest source sample,
    model outputs linearly. Returns (P, residuals, model outputs, rate)."""
    rate, T = markers.rate, P.shape[0]
    model_outputs = dict(markers.model_outputs)
    if not (cfg.target_rate and abs(cfg.target_rate - rate) > 1e-9):
        return P, res, model_outputs, rate
    rate_out = float(cfg.target_rate)
    P_out = resample_positions(P, rate, rate_out)
    t_in = np.arange(T) / rate
    t_out = np.arange(P_out.shape[0]) / rate_out
    near = np.clip(np.rint(t_out * rate).astype(int), 0, T - 1)
    res_out = np.where(np.isnan(P_out[..., 0]), -1.0, np.maximum(res[near], 0.0))
    model_outputs = {
        k: np.column_stack([np.interp(t_out, t_in, v[:, c]) for c in range(v.shape[1])]) if len(v) == T else v
        for k, v in model_outputs.items()
    }
    steps.append("resample")
    return P_out, res_out, model_outputs, rate_out


def _fill_options(cfg: CleanConfig, labels: list[str], rate: float, cluster_of: dict[int, list[int]]) -> FillOptions:
    donors = {}
    for k, v in cfg.donors.items():
        i, j = _resolve(labels, k), _resolve(labels, v)
        if i is not None and j is not None:
            donors[i] = j
    return FillOptions(
        methods=cfg.fill,
        rate=rate,
        spline_max_gap=cfg.spline_max_gap,
        spline_min_context=cfg.spline_min_context,
        spline_kind=cfg.spline_kind,
        rigid_min_markers=cfg.rigid_min_markers,
        rigid_max_donors=cfg.rigid_max_donors,
        rigid_max_gap=cfg.rigid_max_gap,
        pattern_max_gap=cfg.pattern_max_gap,
        two_markers_max_offset=cfg.two_markers_max_offset,
        low_rank_donors=cfg.low_rank_donors,
        low_rank_alpha=cfg.low_rank_alpha,
        max_size_m=cfg.cluster_max_size_m,
        clusters=cluster_of if cfg.clusters is not None else {},
        widen=cfg.rigid_partners,
        pattern_donors=donors,
    )


def _summary(per, labels, T, rate_in, rate_out, T_out, swaps, dropped) -> dict[str, Any]:
    tot = lambda key: int(sum(v[key] for v in per.values()))  # noqa: E731
    filled = {k: int(sum(v["filled"][k] for v in per.values())) for k in FILL_METHODS}
    spikes = int(sum(len(v["spikes"]) for v in per.values()))
    return {
        "markers": len(labels),
        "frames": T,
        "rate_in": rate_in,
        "rate_out": rate_out,
        "frames_out": int(T_out),
        "markers_with_gaps": int(sum(1 for v in per.values() if v["gaps"])),
        "gaps": tot("gaps"),
        "longest_gap": int(max((v["longest_gap"] for v in per.values()), default=0)),
        "missing_before": tot("missing"),
        "filled_spline": filled["spline"],
        "filled_rigid": filled["rigid"],
        "filled_pattern": filled["pattern"],
        "filled_two_markers": filled["two_markers"],
        "filled_low_rank": filled["low_rank"],
        "filled_blended": int(sum(g["stop"] - g["start"] for v in per.values() for g in v["gap_fills"] if g.get("blend"))),
        "spikes_found": spikes,
        "spikes_fixed": tot("spikes_fixed"),
        "swaps_found": len(swaps),
        "swaps_fixed": len(swaps),
        "missing_after": tot("missing_after"),
        "gaps_left": int(sum(len(v["gaps_left"]) for v in per.values())),
        "dropped_labels": len(dropped),
    }


def format_report(report: dict[str, Any], max_markers: int = 12) -> str:
    """A few readable lines of a cleaning report (what the CLI prints)."""
    s = report["summary"]
    lines = [
        f"{report.get('source') or 'markers'}: {s['markers']} markers, {s['frames']:,} frames at {s['rate_in']:g} Hz"
        f" -> {s['frames_out']:,} at {s['rate_out']:g} Hz",
        f"  gaps {s['gaps']} in {s['markers_with_gaps']} markers (longest {s['longest_gap']} fr, {s['missing_before']:,} samples missing)",
        f"  filled spline {s['filled_spline']:,}, rigid {s['filled_rigid']:,}, pattern {s['filled_pattern']:,}, "
        f"two markers {s['filled_two_markers']:,}, low rank {s.get('filled_low_rank', 0):,} "
        f"({s.get('filled_blended', 0):,} of them averaged with a second fill); "
        f"spikes {s['spikes_found']} found, {s['spikes_fixed']} fixed; swaps {s['swaps_found']} found and fixed",
        f"  left missing {s['missing_after']:,} samples in {s['gaps_left']} gaps",
    ]
    worst = sorted(report["markers"].items(), key=lambda kv: -kv[1]["missing"])[:max_markers]
    for lab, v in worst:
        if not (v["missing"] or v["spikes"] or v["swaps"]):
            continue
        f = v["filled"]
        lines.append(
            f"    {lab:<20} gaps {v['gaps']:>3} (longest {v['longest_gap']:>4}) spline {f['spline']:>5} rigid {f['rigid']:>5} "
            f"pattern {f['pattern']:>5} two {f['two_markers']:>5} low rank {f.get('low_rank', 0):>5} "
            f"spikes {len(v['spikes']):>2} swaps {len(v['swaps']):>2} "
            f"left {v['missing_after']:>5}"
        )
    return "\n".join(lines)
