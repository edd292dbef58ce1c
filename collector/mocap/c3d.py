"""C3D: read markers (our numpy reader; ezc3d or the ``c3d`` package in a child process as the
fallback) and write them back.

What the C3D specification and practice require (``docs/mocap-import.md``):
- a sample is missing when its residual word is negative (XYZ = 0 alone is not a gap);
- more than 255 labels continue in ``POINT:LABELS2``, ``LABELS3``, ...;
- more than 65,535 frames: the true count is in ``TRIAL:ACTUAL_END_FIELD`` (two 16-bit words)
  or ``POINT:LONG_FRAMES`` (a scalar: no dimensions);
- Vicon model outputs stored as points are listed in ``POINT:ANGLES``, ``FORCES``, ``MOMENTS``,
  ``POWERS``, ``SCALARS``, ``REACTIONS`` (and the groups ``POINT:TYPE_GROUPS`` names); Plug-in
  Gait's segment points (``PELO``, ``PELA``, ``PELL``, ``PELP``, ... all four of a segment) are
  its "bones": all are kept apart from the markers;
- Intel, DEC and MIPS processors, integer and float storage.

Reading order: ``c3d_format.parse_c3d`` (pure numpy, every size checked against the file, so it
cannot crash or allocate from a lie). A file whose structure it finds broken gives one line at
once; one it cannot read for another reason is tried by ezc3d, then by the ``c3d`` package,
each in a child process with a time and memory limit (``c3d_isolated``), so that a native crash
or a slow file cannot take the caller down.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from collector.mocap.c3d_format import (
    MAX_RATE_HZ,
    C3DContent,
    C3DFormatError,
    frame_count,
    parse_c3d,
    read_header,
    read_points,
    residual_from_word,
)
from collector.mocap.c3d_isolated import read_isolated
from collector.mocap.markers import UNIT_SCALE_TO_M, Markers
from touche import ToucheError

READERS = ("auto", "touche", "ezc3d", "c3d")
MODEL_OUTPUT_GROUPS = {
    "ANGLES": "angles",
    "FORCES": "forces",
    "MOMENTS": "moments",
    "POWERS": "powers",
    "SCALARS": "scalars",
    "REACTIONS": "reactions",
}
# Plug-in Gait's segments: each writes an origin and three axis points (O, A, L, P)
PIG_BONE_SEGMENTS = ("PEL", "HED", "TRX", "LCL", "RCL", "LHU", "RHU", "LRA", "RRA", "LHN", "RHN",
                     "LFE", "RFE", "LTI", "RTI", "LFO", "RFO", "LTO", "RTO")


class MocapReadError(ToucheError):
    """A motion file that cannot be read: the file and the problem, in one line."""

    def __init__(self, path: str | os.PathLike, problem: str) -> None:
        self.path, self.problem = str(path), problem
        super().__init__(f"{path}: {problem}")


# --- reading -------------------------------------------------------------------------------
def read_c3d(path: str | os.PathLike, reader: str = "auto") -> Markers:
    """Markers (file units, NaN gaps, residuals) and model outputs of a C3D file.

    ``reader``: ``"auto"`` (ours, then the libraries for what ours cannot read), ``"touche"``
    (ours only), ``"ezc3d"`` or ``"c3d"`` (that library only, in a child process).
    """
    path = Path(path)
    if reader not in READERS:
        raise ValueError(f"reader must be one of {READERS}, not {reader!r}")
    if path.is_dir():
        raise MocapReadError(path, "is a directory, not a C3D file")
    if not path.exists():
        raise FileNotFoundError(2, "No such file or directory", str(path))
    content, errors = _content(path, reader)
    return _markers(path, content, errors)


def _content(path: Path, reader: str) -> tuple[C3DContent, list[str]]:
    errors: list[str] = []
    if reader in ("auto", "touche"):
        try:
            return parse_c3d(path), errors
        except C3DFormatError as e:
            errors.append(e.problem)
            if e.corrupt or reader == "touche":
                raise MocapReadError(path, f"cannot read this C3D ({e.problem})") from None
    for lib in ("ezc3d", "c3d") if reader == "auto" else (reader,):
        try:
            return _beyond_65535(path, read_isolated(path, lib)), errors
        except C3DFormatError as e:
            errors.append(e.problem)
    raise MocapReadError(path, "cannot read this C3D (" + "; ".join(errors) + ")")


def _beyond_65535(path: Path, c: C3DContent) -> C3DContent:
    """Frames the libraries do not read (ezc3d stops at 65,535), from the point block."""
    T, M = c.xyz.shape[:2]
    n = frame_count(c.params, T)
    if n <= T or not M:
        return c
    xyz, word = read_points(path, read_header(path), M, T, n)
    c.xyz = np.concatenate([c.xyz, xyz])
    c.residuals = np.concatenate([c.residuals, residual_from_word(word, c.scale)])
    return c


def _strings(params: dict, group: str, name: str) -> list[str]:
    """A char parameter's strings ([] when absent); a number where text belongs is damage."""
    v = params.get(group, {}).get(name)
    if v is None:
        return []
    if not isinstance(v, list):
        raise C3DFormatError(f"{group}:{name} holds numbers where the C3D format wants text")
    return [str(x).strip() for x in v]


def _numbers(params: dict, group: str, name: str) -> np.ndarray:
    v = params.get(group, {}).get(name)
    return np.asarray(v, dtype=np.float64).reshape(-1) if isinstance(v, np.ndarray) else np.zeros(0)


def _continued(params: dict, group: str, name: str) -> list[str]:
    """``NAME`` then ``NAME2``, ``NAME3``, ... concatenated (labels beyond 255)."""
    out = _strings(params, group, name)
    k = 2
    while f"{name}{k}" in params.get(group, {}):
        out += _strings(params, group, f"{name}{k}")
        k += 1
    return out


def _output_types(params: dict, labels: list[str]) -> dict[str, str]:
    """label -> type for every point that is a model output, not a marker."""
    groups = dict(MODEL_OUTPUT_GROUPS)
    tg = _strings(params, "POINT", "TYPE_GROUPS")
    for i in range(0, len(tg) - 1, 2):
        kind = tg[i + 1].lower()
        groups.setdefault(tg[i].upper(), kind if kind.endswith("s") else kind + "s")
    out: dict[str, str] = {}
    for grp, typ in groups.items():
        for lab in _continued(params, "POINT", grp):
            if lab:
                out[lab] = typ
    short = [lab.split(":", 1)[-1] for lab in labels]
    present = set(short)
    for lab, sh in zip(labels, short):
        seg = sh[:3]
        if len(sh) == 4 and seg in PIG_BONE_SEGMENTS and sh[3] in "OALP" and all(seg + k in present for k in "OALP"):
            out.setdefault(lab, "bones")
    return out


def _markers(path: Path, c: C3DContent, errors: list[str]) -> Markers:
    try:
        return _markers_of(path, c, errors)
    except C3DFormatError as e:
        raise MocapReadError(path, f"cannot read this C3D ({e.problem})") from None


def _markers_of(path: Path, c: C3DContent, errors: list[str]) -> Markers:
    params = c.params
    n_points = c.xyz.shape[1]
    labels = _continued(params, "POINT", "LABELS")
    if len(labels) < n_points:
        labels += [f"unlabelled_{i}" for i in range(len(labels), n_points)]
    labels = labels[:n_points]
    # gaps from the residual word, never from XYZ = 0
    missing = c.residuals < 0
    xyz = np.where(missing[..., None], np.nan, c.xyz)
    residuals = np.where(missing, -1.0, c.residuals)
    types = _output_types(params, labels)
    keep = [i for i, lab in enumerate(labels) if lab not in types]
    outputs: dict[str, np.ndarray] = {}
    output_types: dict[str, str] = {}
    for i, lab in enumerate(labels):
        if lab in types:
            name = lab if lab not in outputs else f"{lab}_{i}"  # duplicate labels keep both
            outputs[name], output_types[name] = xyz[:, i], types[lab]
    if not (np.isfinite(c.rate) and 0 < c.rate <= MAX_RATE_HZ):  # what a fallback library read
        raise MocapReadError(path, f"has no usable point rate ({c.rate:g} Hz in the header and POINT:RATE)")
    units = (_strings(params, "POINT", "UNITS") or ["mm"])[0].lower() or "mm"
    if units not in UNIT_SCALE_TO_M:
        raise MocapReadError(path, f"POINT:UNITS is {units!r}; expected one of {', '.join(UNIT_SCALE_TO_M)}")
    return Markers(
        positions=xyz[:, keep],
        labels=tuple(labels[i] for i in keep),
        rate=c.rate,
        units=units,
        residuals=residuals[:, keep],
        first_frame=c.first_frame,
        model_outputs=outputs,
        model_output_types=output_types,
        source=str(path),
        meta=_meta(c, labels, errors),
    )


def _meta(c: C3DContent, labels: list[str], errors: list[str]) -> dict[str, Any]:
    params = c.params
    meta: dict[str, Any] = {
        "reader": c.reader,
        "processor": c.processor,
        "storage": c.storage,
        "fallback_reason": "; ".join(errors),
    }
    dups = sorted({lab for lab in labels if labels.count(lab) > 1})
    if dups:
        meta["duplicate_labels"] = dups
    if c.rotations is not None and c.rotations.size:
        meta["rotations"] = c.rotations  # (T, K, 4, 4)
        meta["rotation_labels"] = _continued(params, "ROTATION", "LABELS")
        r = _numbers(params, "ROTATION", "RATE")
        meta["rotation_rate"] = float(r[0]) if r.size else c.rate
    prefixes = _strings(params, "SUBJECTS", "LABEL_PREFIXES")
    if prefixes:
        meta["subject_prefixes"] = prefixes
    processing = {k: float(v[0]) for k, v in params.get("PROCESSING", {}).items() if isinstance(v, np.ndarray) and v.size == 1}
    if processing:
        meta["processing"] = processing  # subject measurements (Plug-in Gait: mm, degrees, kg)
    return meta


# --- writing -------------------------------------------------------------------------------
def write_c3d(markers: Markers, path: str | os.PathLike) -> None:
    """Write markers (and model outputs) as a float C3D readable by ezc3d and Nexus.

    Gaps are written as XYZ = 0 with residual -1 (what Vicon writes); more than 255 labels go
    to ``POINT:LABELS2``...; the first frame goes to ``TRIAL:ACTUAL_START_FIELD``.
    """
    import ezc3d

    labels = list(markers.labels) + list(markers.model_outputs)
    T = markers.n_frames
    xyz = np.concatenate(
        [markers.positions] + [v[:, None, :] for v in markers.model_outputs.values()], axis=1
    ) if markers.model_outputs else markers.positions
    res = np.concatenate(
        [markers.residuals] + [np.where(np.isnan(v).any(axis=1), -1.0, 0.0)[:, None] for v in markers.model_outputs.values()], axis=1
    ) if markers.model_outputs else markers.residuals
    missing = np.isnan(xyz).any(axis=2) | (res < 0)
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [float(markers.rate)]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    pts = np.ones((4, len(labels), T))
    pts[:3] = np.transpose(np.where(missing[..., None], np.nan, xyz), (2, 1, 0))
    c["data"]["points"] = pts
    r = np.where(missing, -1.0, np.maximum(res, 0.0))
    c["data"]["meta_points"] = {"residuals": r.T[None], "camera_masks": np.zeros((7, len(labels), T), dtype=bool)}
    c.add_parameter("POINT", "UNITS", [markers.units])
    first = int(markers.first_frame)
    c.add_parameter("TRIAL", "ACTUAL_START_FIELD", [first % 65536, first // 65536])
    last = first + T - 1
    c.add_parameter("TRIAL", "ACTUAL_END_FIELD", [last % 65536, last // 65536])
    if T > 65535:
        c.add_parameter("POINT", "LONG_FRAMES", float(T))
    by_type: dict[str, list[str]] = {}
    for name, typ in markers.model_output_types.items():
        by_type.setdefault(typ.upper(), []).append(name)
    for grp, names in by_type.items():
        c.add_parameter("POINT", grp, names)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    c.write(str(path))
