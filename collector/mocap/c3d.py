"""C3D: read markers through ezc3d (pure-Python ``c3d`` as the fallback) and write them back.

What the C3D specification and practice require (``docs/mocap-import.md``):
- a sample is missing when its residual word is negative (XYZ = 0 alone is not a gap);
- more than 255 labels continue in ``POINT:LABELS2``, ``LABELS3``, ...;
- more than 65,535 frames: the true count is in ``TRIAL:ACTUAL_END_FIELD`` (two 16-bit words)
  or ``POINT:LONG_FRAMES``; ezc3d stops at 65,535, so the remaining frames are read here from
  the point data block;
- Vicon model outputs stored as points are listed in ``POINT:ANGLES``, ``FORCES``, ``MOMENTS``,
  ``POWERS``, ``SCALARS``, ``REACTIONS`` (and the groups ``POINT:TYPE_GROUPS`` names): they are
  kept apart from the markers;
- Intel, DEC and MIPS processors, integer and float storage (ezc3d refuses MIPS: the ``c3d``
  package reads those).
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from collector.mocap.markers import UNIT_SCALE_TO_M, Markers
from touche import ToucheError

PROCESSORS = {84: "intel", 85: "dec", 86: "mips"}
MODEL_OUTPUT_GROUPS = {
    "ANGLES": "angles",
    "FORCES": "forces",
    "MOMENTS": "moments",
    "POWERS": "powers",
    "SCALARS": "scalars",
    "REACTIONS": "reactions",
}
MAX_C3D_FRAMES = 50_000_000


class MocapReadError(ToucheError):
    """A motion file that cannot be read: the file and the problem, in one line."""

    def __init__(self, path: str | os.PathLike, problem: str) -> None:
        self.path, self.problem = str(path), problem
        super().__init__(f"{path}: {problem}")


# --- the raw header --------------------------------------------------------------------------
def _raw_header(path: Path) -> dict[str, Any]:
    """Processor type and storage from the first bytes, before any library touches the file."""
    with open(path, "rb") as f:
        head = f.read(512)
        if len(head) < 512 or head[1] != 0x50:
            raise MocapReadError(path, "not a C3D file (no C3D header: byte 2 is not 0x50)")
        f.seek((head[0] - 1) * 512)
        pblock = f.read(4)
    if len(pblock) < 4 or pblock[3] not in PROCESSORS:
        raise MocapReadError(path, f"corrupt parameter section (processor byte {pblock[3] if len(pblock) == 4 else 'missing'}; expected 84 Intel, 85 DEC or 86 MIPS)")
    proc = PROCESSORS[pblock[3]]
    endian = ">" if proc == "mips" else "<"
    scale = _decode_float(head[12:16], proc)
    return {
        "processor": proc,
        "endian": endian,
        "points": int(np.frombuffer(head[2:4], endian + "u2")[0]),
        "analog_per_frame": int(np.frombuffer(head[4:6], endian + "u2")[0]),
        "first_frame": int(np.frombuffer(head[6:8], endian + "u2")[0]),
        "last_frame": int(np.frombuffer(head[8:10], endian + "u2")[0]),
        "scale": scale,
        "data_start": int(np.frombuffer(head[16:18], endian + "u2")[0]),
        "storage": "float" if scale < 0 else "integer",
    }


def _decode_float(raw: bytes, proc: str, count: int = 1) -> np.ndarray | float:
    b = np.frombuffer(raw, np.uint8).reshape(-1, 4)
    if proc == "mips":
        out = b.copy().view(">f4").reshape(-1).astype(np.float64)
    elif proc == "dec":
        out = b[:, [2, 3, 0, 1]].copy().view("<f4").reshape(-1).astype(np.float64) / 4.0
    else:
        out = b.copy().view("<f4").reshape(-1).astype(np.float64)
    return float(out[0]) if count == 1 and out.size == 1 else out


def _parameter_section_problem(path: Path) -> str:
    """Walk the parameter records (cheap) and describe the first inconsistency, or ''.

    ezc3d takes many seconds to give up on some corrupt sections; this check fails fast.
    """
    data = path.read_bytes()
    start = (data[0] - 1) * 512
    end = min(len(data), start + data[start + 2] * 512)
    endian = ">" if data[start + 3] == 86 else "<"

    def s8(x: int) -> int:
        return x - 256 if x > 127 else x

    i = start + 4
    for _ in range(100_000):
        if i + 2 > end:
            return f"a record runs past the end of the section (byte {i})"
        n = abs(s8(data[i]))
        if n == 0:
            return ""
        name = data[i + 2:i + 2 + n]
        if not all(32 < c < 127 for c in name):
            return f"unreadable parameter name at byte {i}"
        j = i + 2 + n
        nxt = int(np.frombuffer(data[j:j + 2], endian + "i2")[0])
        if s8(data[i + 1]) > 0:  # a parameter: type, dimensions, data
            typ = s8(data[j + 2])
            if typ not in (-1, 1, 2, 4):
                return f"parameter {name.decode()} has type {typ}"
            nd = data[j + 3]
            size = abs(typ) * int(np.prod(list(data[j + 4:j + 4 + nd]))) if nd else abs(typ)
            if nxt and j + 4 + nd + size > j + nxt:
                return f"parameter {name.decode()} overruns the next record"
        if nxt == 0:
            return ""
        if nxt < 0 or j + nxt > end:
            return f"record {name.decode()} points outside the section"
        i = j + nxt
    return "too many records"


# --- parameters, one interface over both libraries ------------------------------------------
class _Params:
    def __init__(self, get) -> None:
        self._get = get

    def get(self, group: str, name: str) -> Any:
        try:
            return self._get(group, name)
        except (KeyError, AttributeError, ValueError, TypeError):
            return None

    def strings(self, group: str, name: str) -> list[str]:
        v = self.get(group, name)
        if v is None:
            return []
        if isinstance(v, str):
            return [v.strip()]
        return [str(s).strip() for s in np.asarray(v).reshape(-1)]

    def numbers(self, group: str, name: str) -> np.ndarray:
        v = self.get(group, name)
        if v is None:
            return np.zeros(0)
        try:
            return np.asarray(v, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            return np.zeros(0)

    def continued(self, group: str, name: str) -> list[str]:
        """``NAME`` then ``NAME2``, ``NAME3``, ... concatenated (labels beyond 255)."""
        out = self.strings(group, name)
        k = 2
        while True:
            more = self.get(group, f"{name}{k}")
            if more is None:
                return out
            out += self.strings(group, f"{name}{k}")
            k += 1


def _ezc3d_params(c: Any) -> _Params:
    prm = c["parameters"]

    def get(group: str, name: str) -> Any:
        return prm[group][name]["value"]

    return _Params(get)


def _c3dpkg_params(reader: Any) -> _Params:
    def get(group: str, name: str) -> Any:
        p = reader.get(f"{group}:{name}")
        if p is None:
            raise KeyError(name)
        if p.bytes_per_element == -1:
            return list(p.string_array.reshape(-1)) if len(p.dimensions) > 1 else [p.string_value]
        if p.bytes_per_element == 4:
            return p.float_array
        if p.bytes_per_element == 2:
            return p.int16_array
        return p.int8_array

    return _Params(get)


# --- reading -------------------------------------------------------------------------------
def _true_frame_count(params: _Params, header_frames: int) -> int:
    end = params.numbers("TRIAL", "ACTUAL_END_FIELD")
    start = params.numbers("TRIAL", "ACTUAL_START_FIELD")
    n = header_frames
    if end.size >= 2:
        e = int(end[0]) % 65536 + int(end[1]) * 65536
        s = int(start[0]) % 65536 + int(start[1]) * 65536 if start.size >= 2 else 1
        n = max(n, e - s + 1)
    long = params.numbers("POINT", "LONG_FRAMES")
    if long.size:
        n = max(n, int(long[0]))
    return n


def _first_frame(params: _Params, header_first: int) -> int:
    start = params.numbers("TRIAL", "ACTUAL_START_FIELD")
    if start.size >= 2:
        return int(start[0]) % 65536 + int(start[1]) * 65536
    return header_first


def _read_point_block(path: Path, hdr: dict[str, Any], n_points: int, analog_words: int, start: int, stop: int) -> tuple[np.ndarray, np.ndarray]:
    """Frames [start, stop) of the point data: positions (T, M, 3) and residual words (T, M)."""
    is_float = hdr["storage"] == "float"
    size = 4 if is_float else 2
    frame_words = 4 * n_points + analog_words
    frame_bytes = frame_words * size
    offset = (hdr["data_start"] - 1) * 512 + start * frame_bytes
    count = stop - start
    with open(path, "rb") as f:
        f.seek(offset)
        raw = f.read(count * frame_bytes)
    count = len(raw) // frame_bytes
    raw = raw[: count * frame_bytes]
    if is_float:
        vals = _decode_float(raw, hdr["processor"], count=0)
        vals = np.asarray(vals).reshape(count, frame_words)[:, : 4 * n_points].reshape(count, n_points, 4)
        xyz = vals[..., :3]
        word = vals[..., 3]
    else:
        vals = np.frombuffer(raw, hdr["endian"] + "i2").reshape(count, frame_words)[:, : 4 * n_points]
        vals = vals.reshape(count, n_points, 4).astype(np.float64)
        xyz = vals[..., :3] * abs(hdr["scale"])
        word = vals[..., 3]
    return xyz, word


def _residual_from_word(word: np.ndarray, scale: float) -> np.ndarray:
    """Residual from the fourth word: negative = missing; else one byte × |POINT:SCALE|.

    The byte is the one ezc3d decodes (the high byte of the 16-bit word), so that every reader
    path gives the same residuals; the ``c3d`` package decodes the other byte (its "cameras").
    """
    w = np.asarray(word, dtype=np.float64)
    iw = np.where(np.isfinite(w), w, -1).astype(np.int64)
    return np.where(iw < 0, -1.0, ((iw >> 8) & 0xFF) * abs(scale))


def _via_ezc3d(path: Path) -> tuple[np.ndarray, np.ndarray, _Params, dict[str, Any], Any]:
    import ezc3d

    c = ezc3d.c3d(str(path))
    pts = np.asarray(c["data"]["points"], dtype=np.float64)  # (4, M, T)
    res = np.asarray(c["data"]["meta_points"]["residuals"], dtype=np.float64)  # (1, M, T)
    xyz = np.transpose(pts[:3], (2, 1, 0))
    residuals = res[0].T if res.size else np.zeros(xyz.shape[:2])
    h = c["header"]["points"]
    info = {"rate": float(h["frame_rate"]), "first_frame": int(h["first_frame"]) + 1, "reader": "ezc3d"}
    rotations = c["data"].get("rotations") if hasattr(c["data"], "get") else None
    return xyz, residuals, _ezc3d_params(c), info, rotations


def _via_c3dpkg(path: Path) -> tuple[np.ndarray, np.ndarray, _Params, dict[str, Any], Any]:
    import c3d as c3dpkg

    with open(path, "rb") as handle, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = c3dpkg.Reader(handle)
        frames = [p.copy() for _, p, _ in reader.read_frames(copy=False)]
        rate = float(reader.point_rate)
        first = int(reader.first_frame)
        params = _c3dpkg_params(reader)
    m = len(frames[0]) if frames else int(reader.point_used)
    arr = np.stack(frames) if frames else np.zeros((0, m, 5))
    xyz = arr[..., :3].astype(np.float64)
    residuals = arr[..., 3].astype(np.float64)
    return xyz, residuals, params, {"rate": rate, "first_frame": first, "reader": "c3d"}, None


def read_c3d(path: str | os.PathLike) -> Markers:
    """Markers (file units, NaN gaps, residuals) and model outputs of a C3D file."""
    path = Path(path)
    if path.is_dir():
        raise MocapReadError(path, "is a directory, not a C3D file")
    if not path.exists():
        raise FileNotFoundError(2, "No such file or directory", str(path))
    hdr = _raw_header(path)
    errors = []
    result = None
    problem = _parameter_section_problem(path) if hdr["processor"] != "mips" else ""
    if problem:
        errors.append(f"corrupt parameter section: {problem}")
    elif hdr["processor"] != "mips":
        try:
            result = _via_ezc3d(path)
        except (RuntimeError, OSError, ValueError, IndexError, MemoryError) as e:
            errors.append("ezc3d: " + (str(e).splitlines()[0].split(". If you want")[0] if str(e) else type(e).__name__))
    if result is None:
        try:
            result = _via_c3dpkg(path)
        except Exception as e:  # any failure of the fallback means a bad file
            errors.append(f"c3d: {str(e).splitlines()[0] if str(e) else type(e).__name__}")
    if result is None:
        raise MocapReadError(path, "cannot read this C3D (" + "; ".join(errors) + ")")
    xyz, residuals, params, info, rotations = result
    if info["reader"] == "c3d" and xyz.shape[1]:
        # residuals as ezc3d decodes them (see _residual_from_word), from the same words
        _, word = _read_point_block(path, hdr, xyz.shape[1], int(hdr["analog_per_frame"]), 0, xyz.shape[0])
        if word.shape == residuals.shape:
            residuals = np.where(residuals < 0, -1.0, _residual_from_word(word, hdr["scale"]))

    labels = params.continued("POINT", "LABELS")
    n_points = xyz.shape[1]
    if len(labels) < n_points:
        labels += [f"unlabelled_{i}" for i in range(len(labels), n_points)]
    labels = labels[:n_points]
    # frames beyond what the library read (files over 65,535 frames)
    n_true = _true_frame_count(params, xyz.shape[0])
    if n_true > MAX_C3D_FRAMES:
        raise MocapReadError(path, f"claims {n_true:,} frames: corrupt or absurd")
    if n_true > xyz.shape[0] and n_points:
        analog_words = int(hdr["analog_per_frame"])
        extra, word = _read_point_block(path, hdr, n_points, analog_words, xyz.shape[0], n_true)
        xyz = np.concatenate([xyz, extra])
        residuals = np.concatenate([residuals, _residual_from_word(word, hdr["scale"])])
    # gaps from the residual word, never from XYZ = 0
    missing = residuals < 0
    xyz = xyz.copy()
    xyz[missing] = np.nan
    residuals = np.where(missing, -1.0, residuals)

    # model outputs apart from markers
    groups = dict(MODEL_OUTPUT_GROUPS)
    tg = params.strings("POINT", "TYPE_GROUPS")
    for i in range(0, len(tg) - 1, 2):
        groups.setdefault(tg[i].upper(), tg[i + 1].lower() + "s" if not tg[i + 1].lower().endswith("s") else tg[i + 1].lower())
    output_type: dict[str, str] = {}
    for grp, typ in groups.items():
        for lab in params.continued("POINT", grp):
            if lab:
                output_type[lab] = typ
    keep = [i for i, lab in enumerate(labels) if lab not in output_type]
    outputs = {labels[i]: xyz[:, i] for i in range(n_points) if labels[i] in output_type}
    types = {k: output_type[k] for k in outputs}

    units = (params.strings("POINT", "UNITS") or ["mm"])[0].lower() or "mm"
    meta: dict[str, Any] = {
        "reader": info["reader"],
        "processor": hdr["processor"],
        "storage": hdr["storage"],
        "fallback_reason": "; ".join(errors),
    }
    if units not in UNIT_SCALE_TO_M:
        raise MocapReadError(path, f"POINT:UNITS is {units!r}; expected one of {', '.join(UNIT_SCALE_TO_M)}")
    if rotations is not None and np.asarray(rotations).size:
        rot = np.asarray(rotations, dtype=np.float64)  # (4, 4, K, T)
        meta["rotations"] = np.transpose(rot, (3, 2, 0, 1))  # (T, K, 4, 4)
        meta["rotation_labels"] = params.continued("ROTATION", "LABELS")
        r = params.numbers("ROTATION", "RATE")
        meta["rotation_rate"] = float(r[0]) if r.size else info["rate"]
    prefixes = params.strings("SUBJECTS", "LABEL_PREFIXES")
    if prefixes:
        meta["subject_prefixes"] = prefixes
    rate = info["rate"]
    if not rate > 0:
        pr = params.numbers("POINT", "RATE")
        rate = float(pr[0]) if pr.size and pr[0] > 0 else 0.0
    if not rate > 0:
        raise MocapReadError(path, "has no point rate (POINT:RATE and the header are 0)")
    return Markers(
        positions=xyz[:, keep],
        labels=tuple(labels[i] for i in keep),
        rate=rate,
        units=units,
        residuals=residuals[:, keep],
        first_frame=_first_frame(params, info["first_frame"]),
        model_outputs=outputs,
        model_output_types=types,
        source=str(path),
        meta=meta,
    )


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
