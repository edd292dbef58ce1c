"""The import pipeline: files -> read -> clean -> map -> resample -> ``MocapClip`` -> mocap.h5.

One :class:`Take` per file (kind, direction, clip name, optional mapping and crop); a manifest
(JSON, ``docs/mocap-import.md``) lists many. :func:`import_take` runs one take and never raises
for a bad file: the :class:`TakeResult` carries the one-line error instead, so a batch goes on.
:func:`write_dataset` writes the clips of the takes that worked.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from collector.mocap.bvh import BvhClip, read_bvh
from collector.mocap.c3d import MocapReadError, read_c3d, write_c3d
from collector.mocap.clean import CleanConfig, clean, up_to_y
from collector.mocap.clean import format_report as clean_format_report
from collector.mocap.mapping import Mapped, Mapping, MappingError, load_mapping, map_bvh, map_markers
from collector.mocap.markers import UNIT_SCALE_TO_M, Markers
from collector.mocap.nexus_csv import read_nexus_csv
from touche import ToucheError
from touche.data import Dataset, MocapClip
from touche.data.atomic import write_text
from touche.data.names import check_name
from touche.data.schema import CLIP_KINDS, MOCAP_FPS, class_index
from touche.data.store import default_writer
from touche.skeleton import Skeleton, default_skeleton

READERS = {".c3d": "c3d", ".csv": "nexus-csv", ".bvh": "bvh"}


class MocapImportError(ToucheError):
    """A take or manifest that cannot be imported (file and problem in one line)."""


@dataclass
class Take:
    path: Path
    kind: str = "defence"
    direction: int = 0
    name: str = ""
    mapping: Mapping | None = None
    start: float | None = None  # seconds, crop
    stop: float | None = None

    def __post_init__(self) -> None:
        self.path = Path(self.path)
        if self.kind not in CLIP_KINDS:
            raise MocapImportError(f"{self.path}: kind {self.kind!r} is not one of {', '.join(CLIP_KINDS)}")
        try:
            self.direction = class_index(self.direction)
        except ValueError as e:
            raise MocapImportError(f"{self.path}: {e}") from None
        if not self.name:
            self.name = clip_name(self.path.stem)
        try:  # the name becomes a clip group and maybe a file: refused here, before any import
            check_name(self.name, "clip name")
        except ToucheError as e:
            raise MocapImportError(f"{self.path}: {e}") from None


def c3d_out_path(out: Path, take: Take) -> Path:
    """Where ``--c3d-out OUT`` puts the cleaned markers of ``take``: OUT itself when it names a
    .c3d file, else ``OUT/NAME.c3d``."""
    if out.suffix.lower() != ".c3d" or (out.exists() and out.is_dir()):
        return out / f"{take.name}.c3d"
    return out


@dataclass
class TakeResult:
    take: Take
    raw: Markers | BvhClip | None = None
    cleaned: Markers | None = None  # metres, Y up, at the target rate
    report: dict[str, Any] = field(default_factory=dict)
    mapped: Mapped | None = None
    clip: MocapClip | None = None
    error: str = ""
    c3d_out: str = ""

    @property
    def ok(self) -> bool:
        return not self.error


def clip_name(stem: str) -> str:
    name = re.sub(r"[^A-Za-z0-9_.-]+", "_", stem).strip("_.")
    return name or "clip"


# --- reading -------------------------------------------------------------------------------
def read_source(path: str | os.PathLike) -> Markers | BvhClip:
    """Read any supported file by its suffix."""
    path = Path(path)
    if not path.exists():
        raise MocapReadError(path, "no such file")
    kind = READERS.get(path.suffix.lower())
    if kind == "c3d":
        return read_c3d(path)
    if kind == "nexus-csv":
        return read_nexus_csv(path)
    if kind == "bvh":
        return read_bvh(path)
    raise MocapReadError(path, f"unknown file type {path.suffix or '(none)'}; expected {', '.join(READERS)}")


def crop_markers(m: Markers, start: float | None, stop: float | None) -> Markers:
    if start is None and stop is None:
        return m
    t = m.time()
    keep = (t >= (start or 0.0)) & (t < (stop if stop is not None else np.inf))
    idx = np.flatnonzero(keep)
    if idx.size == 0:
        raise MocapReadError(m.source, f"crop {start}..{stop} s leaves no frames")
    sl = slice(idx[0], idx[-1] + 1)
    return m.replace(
        positions=m.positions[sl],
        residuals=m.residuals[sl],
        first_frame=m.first_frame + int(idx[0]),
        model_outputs={k: v[sl] for k, v in m.model_outputs.items()},
    )


# --- cleaning (collector.mocap.clean) -----------------------------------------------------
def clean_options_from(spec: str | os.PathLike | dict[str, Any], base: Path | None = None) -> dict[str, Any]:
    """Cleaning options from a config file (JSON/TOML) or a dict, without the keys the import
    sets itself (``target_rate`` follows ``--fps``, ``up_axis`` the mapping, unset ``units``)."""
    if isinstance(spec, dict):
        opts = CleanConfig.from_dict(spec).to_dict()
        given = set(spec)
    else:
        path = Path(spec) if base is None else base / spec
        opts = CleanConfig.from_file(path).to_dict()
        given = set(opts)
    for key in ("target_rate", "up_axis"):
        if key not in given or not isinstance(spec, dict):
            opts.pop(key, None)
    if opts.get("units") is None:
        opts.pop("units", None)
    return opts


def make_clean_config(
    fps: float | None, up_axis: str = "Z", units: str = "", overrides: dict[str, Any] | None = None
) -> CleanConfig:
    """A ``CleanConfig`` with the target rate (None: keep the source rate) and source axes."""
    kw: dict[str, Any] = {"target_rate": fps, "up_axis": up_axis}
    if units:
        kw["units"] = units
    names = {f.name for f in dataclasses.fields(CleanConfig)}
    for k, v in (overrides or {}).items():
        if k not in names:
            raise MocapImportError(f"cleaning has no option {k!r} (options: {', '.join(sorted(names))})")
        kw[k] = v
    try:
        return CleanConfig(**kw)
    except (TypeError, ValueError, ToucheError) as e:
        raise MocapImportError(f"bad cleaning options: {e}") from None


def clean_markers(markers: Markers, config: CleanConfig) -> tuple[Markers, dict[str, Any]]:
    if markers.n_markers == 0:
        m = markers.in_metres()
        return m, {"summary": {"markers": 0, "frames": m.n_frames, "note": "no markers to clean"}, "markers": {}}
    cleaned, report = clean(markers, config)
    return cleaned, jsonable(report)


def to_source_frame(cleaned: Markers, up_axis: str, units: str) -> Markers:
    """Cleaned markers (metres, Y up) back to the source's axes and units, for ``--c3d-out``."""
    A = up_to_y(up_axis)  # the rotation cleaning applied
    pos = cleaned.in_metres().positions @ A  # inverse of p @ A.T
    scale = UNIT_SCALE_TO_M[units]
    outputs = dict(cleaned.model_outputs)
    return cleaned.replace(positions=pos / scale, units=units, model_outputs=outputs)


def jsonable(obj: Any) -> Any:
    """Numbers, strings, lists and dicts only (numpy scalars and arrays converted)."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


# --- resampling of mapped clips (BVH sources) ---------------------------------------------
def resample_mapped(mapped: Mapped, rate: float, fps: float) -> Mapped:
    """Positions linearly, rotations by slerp, from ``rate`` to ``fps``."""
    T = mapped.joint_pos.shape[0]
    if abs(rate - fps) < 1e-4 * fps or T < 2:  # BVH frame times are rounded (0.0333333)
        return mapped
    t_src = np.arange(T) / rate
    t_new = np.minimum(np.arange(0.0, t_src[-1] + 1e-9, 1.0 / fps), t_src[-1])  # slerp refuses t > t_src[-1] by 1 ulp

    def lin(a: np.ndarray) -> np.ndarray:
        flat = a.reshape(T, -1)
        out = np.empty((t_new.size, flat.shape[1]))
        for c in range(flat.shape[1]):
            out[:, c] = np.interp(t_new, t_src, flat[:, c])
        return out.reshape((t_new.size,) + a.shape[1:])

    J = mapped.joint_rot.shape[1]
    rot = np.empty((t_new.size, J, 4))
    for j in range(J):
        rot[:, j] = Slerp(t_src, Rotation.from_quat(mapped.joint_rot[:, j]))(t_new).as_quat()
    dots = np.sum(rot[1:] * rot[:-1], axis=-1)
    rot[1:] *= np.cumprod(np.where(dots < 0, -1.0, 1.0), axis=0)[..., None]
    return dataclasses.replace(
        mapped, joint_pos=lin(mapped.joint_pos), joint_rot=rot, sword=lin(mapped.sword), opponent_sword=lin(mapped.opponent_sword)
    )


# --- one take ------------------------------------------------------------------------------
@dataclass
class ImportOptions:
    fps: float = MOCAP_FPS
    mapping: Mapping | None = None  # default for takes without their own
    skeleton: Skeleton | None = None
    height_m: float | None = None
    up_axis: str | None = None  # markers without a mapping: the source's up (default Z)
    c3d_out: Path | None = None
    clean_options: dict[str, Any] = field(default_factory=dict)


def import_take(take: Take, opts: ImportOptions) -> TakeResult:
    """Read, clean, map and resample one take; errors come back in ``result.error``."""
    res = TakeResult(take)
    try:
        _run_take(res, opts)
    except (ToucheError, FileNotFoundError, IsADirectoryError, PermissionError) as e:
        msg = str(e)
        if isinstance(e, OSError) and not isinstance(e, ToucheError):
            msg = f"{e.filename or take.path}: {e.strerror}"
        res.error = msg if str(take.path) in msg or take.path.name in msg else f"{take.path}: {msg}"
    return res


def _run_take(res: TakeResult, opts: ImportOptions) -> None:
    take = res.take
    mapping = take.mapping or opts.mapping
    raw = read_source(take.path)
    res.raw = raw
    fps = float(opts.fps)
    if isinstance(raw, BvhClip):
        if mapping is not None and mapping.source != "bvh":
            raise MappingError(take.path, f"is a BVH file but the mapping {Path(mapping.path).name} is for markers")
        res.report = {
            "summary": {"source": "bvh", "joints": raw.n_joints, "frames": raw.n_frames, "rate": round(raw.rate, 6), "target_fps": fps},
        }
        if mapping is None:
            return
        first = int(round(take.start * raw.rate)) if take.start else 0
        last = int(round(take.stop * raw.rate)) if take.stop else raw.n_frames
        clip = raw if (first, last) == (0, raw.n_frames) else dataclasses.replace(raw, local_pos=raw.local_pos[first:last], local_rot=raw.local_rot[first:last])
        if clip.n_frames == 0:
            raise MocapReadError(take.path, "the crop leaves no frames")
        mapped = map_bvh(clip, mapping, skeleton=opts.skeleton)
        mapped = resample_mapped(mapped, raw.rate, fps)
        res.report["summary"]["frames_out"] = int(mapped.joint_pos.shape[0])
    else:
        if mapping is not None and mapping.source != "markers":
            raise MappingError(take.path, f"holds markers but the mapping {Path(mapping.path).name} is for BVH")
        markers = crop_markers(raw, take.start, take.stop)
        up = (mapping.up_axis if mapping else None) or opts.up_axis or "Z"
        units = mapping.units if mapping and mapping.units else ""
        if opts.c3d_out is not None:
            at_source, _ = clean_markers(markers, make_clean_config(None, up, units, opts.clean_options))
            out = c3d_out_path(opts.c3d_out, take)
            write_c3d(to_source_frame(at_source, up, markers.units), out)
            res.c3d_out = str(out)
        cleaned, report = clean_markers(markers, make_clean_config(fps, up, units, opts.clean_options))
        res.cleaned, res.report = cleaned, report
        if mapping is None:
            return
        if cleaned.n_markers == 0:
            raise MappingError(take.path, "has no markers to map" + (" (it holds a ROTATION group of segment poses, not markers)" if "rotations" in raw.meta else ""))
        mapped = map_markers(cleaned, mapping, skeleton=opts.skeleton)
        if abs(cleaned.rate - fps) > 1e-4 * fps:
            mapped = resample_mapped(mapped, cleaned.rate, fps)
    res.mapped = mapped
    res.report["mapping"] = jsonable(mapped.info | {"file": Path(mapping.path).name, "name": mapping.name})
    n = mapped.joint_pos.shape[0]
    attrs: dict[str, Any] = {}
    for key in mapped.info.get("absent", []):
        attrs[key] = "absent"
    res.clip = MocapClip(
        name=take.name,
        t=np.arange(n) / fps,
        joint_pos=mapped.joint_pos,
        joint_rot=mapped.joint_rot,
        sword=mapped.sword,
        opponent_sword=mapped.opponent_sword,
        fps=fps,
        kind=take.kind,
        direction=take.direction,
        source=str(take.path),
        cleaning=res.report,
        attrs=attrs,
    )
    problems = res.clip.problems()
    if problems:
        raise MappingError(take.path, f"mapped clip is not valid: {problems[0]}")


def import_takes(takes: list[Take], opts: ImportOptions) -> list[TakeResult]:
    """Import every take with one skeleton (``opts.skeleton``, else sized from the first take)."""
    results = []
    if opts.skeleton is None and opts.height_m:
        opts = dataclasses.replace(opts, skeleton=default_skeleton(opts.height_m))
    for take in takes:
        r = import_take(take, opts)
        if r.ok and r.mapped is not None and opts.skeleton is None:
            opts = dataclasses.replace(opts, skeleton=r.mapped.skeleton)
        results.append(r)
    names: dict[str, int] = {}
    for r in results:  # unique clip names
        if r.clip is not None:
            k = names.get(r.clip.name, 0)
            names[r.clip.name] = k + 1
            if k:
                r.clip = r.clip.replace(name=f"{r.clip.name}_{k + 1}")
    return results


def write_dataset(results: list[TakeResult], out: str | os.PathLike, *, overwrite: bool = True) -> int:
    """Write the clips that imported; returns how many."""
    clips = [r for r in results if r.ok and r.clip is not None]
    if not clips:
        raise MocapImportError(f"{out}: no take imported, nothing written")
    with Dataset.create(out, "mocap", overwrite=overwrite, writer=default_writer("touche import-mocap")) as ds:
        ds.write_skeleton(clips[0].mapped.skeleton)
        for r in clips:
            ds.write_clip(r.clip)
    return len(clips)


def report_document(results: list[TakeResult]) -> dict[str, Any]:
    files = []
    for r in results:
        entry: dict[str, Any] = {"file": str(r.take.path), "status": "ok" if r.ok else "error"}
        if r.error:
            entry["error"] = r.error
        if r.clip is not None:
            entry.update(clip=r.clip.name, kind=r.clip.kind, direction=r.clip.direction, frames=r.clip.n_frames)
        if r.c3d_out:
            entry["c3d_out"] = r.c3d_out
        entry["report"] = r.report
        files.append(entry)
    return jsonable({"files": files, "ok": sum(r.ok for r in results), "failed": sum(not r.ok for r in results)})


# --- manifest ------------------------------------------------------------------------------
def load_manifest(path: str | os.PathLike, defaults: dict[str, Any] | None = None) -> tuple[list[Take], dict[str, Any]]:
    """Takes of a manifest file and its global options (``mapping``, ``fps``)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MocapImportError(f"{path}: no such manifest") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise MocapImportError(f"{path}: not a readable JSON manifest ({e})") from None
    if not isinstance(data, dict) or not isinstance(data.get("takes"), list):
        raise MocapImportError(f"{path}: a manifest is an object with a list \"takes\"")
    base = path.parent
    defaults = dict(defaults or {})
    glob: dict[str, Any] = {}
    if data.get("mapping"):
        glob["mapping"] = load_mapping(base / data["mapping"])
    if data.get("fps"):
        glob["fps"] = float(data["fps"])
    if data.get("clean"):
        glob["clean_options"] = clean_options_from(data["clean"], base)
    cache: dict[str, Mapping] = {}
    takes = []
    for i, t in enumerate(data["takes"]):
        if not isinstance(t, dict) or "file" not in t:
            raise MocapImportError(f"{path}: takes[{i}] needs a \"file\"")
        unknown = set(t) - {"file", "kind", "direction", "name", "mapping", "start", "stop"}
        if unknown:
            raise MocapImportError(f"{path}: takes[{i}] has unknown keys {sorted(unknown)}")
        m = None
        if t.get("mapping"):
            key = str(base / t["mapping"])
            if key not in cache:
                cache[key] = load_mapping(key)
            m = cache[key]
        takes.append(
            Take(
                path=base / t["file"],
                kind=t.get("kind", defaults.get("kind", "defence")),
                direction=t.get("direction", defaults.get("direction", 0)),
                name=t.get("name", ""),
                mapping=m,
                start=t.get("start"),
                stop=t.get("stop"),
            )
        )
    return takes, glob


def import_manifest(
    manifest: str | os.PathLike, out: str | os.PathLike | None = None, *, fps: float | None = None,
    report: str | os.PathLike | None = None, **options: Any,
) -> list[TakeResult]:
    """One call for a generator: import every take of a manifest, write ``out`` and the report.

    ``options`` go to :class:`ImportOptions` (``height_m``, ``skeleton``, ``clean_options``...).
    Failed takes are in the results with their error; ``out`` holds the clips that worked.
    """
    takes, glob = load_manifest(manifest)
    options.setdefault("clean_options", glob.get("clean_options", {}))
    opts = ImportOptions(fps=fps or glob.get("fps", MOCAP_FPS), mapping=glob.get("mapping"), **options)
    results = import_takes(takes, opts)
    if report is not None:
        write_text(report, json.dumps(report_document(results), indent=2) + "\n")
    if out is not None:
        write_dataset(results, out)
    return results


# --- printing ------------------------------------------------------------------------------
def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return ", ".join(_fmt(x) for x in v) if v else "-"
    if isinstance(v, dict):
        return ", ".join(f"{k} {_fmt(x)}" for k, x in v.items()) if v else "-"
    return str(v)


def _per_marker(report: dict[str, Any]) -> dict[str, dict[str, Any]]:
    for key in ("markers", "per_marker"):
        v = report.get(key)
        if isinstance(v, dict) and all(isinstance(x, dict) for x in v.values()):
            return v
        if isinstance(v, list) and all(isinstance(x, dict) for x in v):
            return {str(x.get("label", x.get("name", i))): x for i, x in enumerate(v)}
    return {}


def _is_nonzero(v: Any) -> bool:
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return v != 0
    if isinstance(v, (list, dict, str)):
        return bool(v)
    return bool(v)


def format_report(report: dict[str, Any], *, max_markers: int = 12) -> str:
    """The report of one take, readably: the cleaning pipeline's own lines when it made the
    report, else summary lines and one row per marker with findings; then the mapping."""
    lines = _cleaning_lines(report, max_markers)
    if not lines:
        lines = _summary_lines(report) + _marker_lines(report, max_markers)
    return "\n".join(lines + _mapping_lines(report))


def _cleaning_lines(report: dict[str, Any], max_markers: int) -> list[str]:
    """The cleaning pipeline's own report (``clean.format_report``), indented, with its first
    line's source named "cleaned"; none where the pipeline did not make the report."""
    if not ("steps" in report and "markers" in report and "summary" in report):
        return []
    try:
        lines = ["  " + ln for ln in clean_format_report(report, max_markers=max_markers).splitlines()]
        src = str(report.get("source") or "")
        if src and lines and lines[0].startswith(f"  {src}: "):
            lines[0] = "  cleaned: " + lines[0][len(src) + 4:]
        lines.append(f"  steps  {', '.join(report['steps'])}")
    except (KeyError, TypeError, ValueError):
        return []
    return lines


def _summary_lines(report: dict[str, Any]) -> list[str]:
    """One line per summary entry, aligned, and the steps in one line."""
    lines = []
    summary = report.get("summary", {})
    if summary:
        width = max(len(k) for k in summary)
        for k, v in summary.items():
            lines.append(f"  {k:<{width}}  {_fmt(v)}")
    steps = report.get("steps")
    if isinstance(steps, (list, dict)) and steps:
        lines.append(f"  steps  {_fmt(list(steps) if isinstance(steps, dict) else [s.get('name', s) if isinstance(s, dict) else s for s in steps])}")
    return lines


def _marker_lines(report: dict[str, Any], max_markers: int) -> list[str]:
    """A table of the markers with findings (at most ``max_markers`` rows), then how many
    markers had none."""
    per = _per_marker(report)
    rows = {k: v for k, v in per.items() if any(_is_nonzero(x) for x in v.values() if not isinstance(x, str))}
    if not rows:
        return [f"  all {len(per)} markers without findings"] if per else []
    cols: list[str] = []
    for v in rows.values():
        for k, x in v.items():
            if k not in cols and not isinstance(x, (dict, list)) and k not in ("label", "name"):
                cols.append(k)
    namew = min(28, max(len(k) for k in rows))
    lines = ["  " + f"{'marker':<{namew}}  " + "  ".join(f"{c:>10}" for c in cols)]
    for i, (name, v) in enumerate(rows.items()):
        if i == max_markers:
            lines.append(f"  ... {len(rows) - max_markers} more markers with findings")
            break
        lines.append("  " + f"{name[:namew]:<{namew}}  " + "  ".join(f"{_fmt(v.get(c, '')):>10}" for c in cols))
    clean_count = len(per) - len(rows)
    if clean_count:
        lines.append(f"  ({clean_count} markers without findings)")
    return lines


def _mapping_lines(report: dict[str, Any]) -> list[str]:
    m = report.get("mapping")
    if not m:
        return []
    out = [f"  mapping {m.get('file', '')}: skeleton {m.get('skeleton_height_m', 0):.2f} m, floor at {m.get('floor_m', 0):.3f} m"]
    if m.get("frames_interpolated"):
        out.append(f"    markers interpolated for the mapping (frames): {_fmt(m['frames_interpolated'])}")
    if m.get("derived_from_rest"):
        out.append(f"    joints placed from the rest pose: {_fmt(m['derived_from_rest'])}")
    if m.get("absent"):
        out.append(f"    absent (stored as zeros): {_fmt(m['absent'])}")
    return out
