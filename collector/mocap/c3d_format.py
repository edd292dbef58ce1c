"""A C3D reader in numpy: header, parameter section, point data and the ``ROTATION`` block.

Every file is treated as hostile. Nothing is allocated from a size the file states until the
bytes that size needs are known to be there: a parameter's dimensions are bounded by its
record, the point block by the file's length, so a 40 KB file cannot ask for gigabytes. Pure
Python and numpy, so a damaged file gives a :class:`C3DFormatError` (one line) and never a
native crash. What the C3D specification (c3d.org, "The C3D File Format User Guide") says, and
what this reads:

- the header's first byte is the parameter section's 512-byte block (1-based), the second 0x50;
  the processor byte of the parameter section (84 Intel, 85 DEC, 86 MIPS) sets the byte order
  of every integer and the float format (IEEE little-endian, VAX F, IEEE big-endian);
- parameter records: signed name length (negative: locked), signed group id (negative: a
  group), the name, a 16-bit offset to the next record, then for a parameter its type (-1
  char, 1 byte, 2 int16, 4 float), its dimensions (none: a scalar, such as Vicon's
  ``POINT:LONG_FRAMES``; a zero dimension: an empty value) and the data, column-major;
- frames of ``POINT:USED`` x (X, Y, Z, word) then the analog samples, as int16 x ``POINT:SCALE``
  (``SCALE`` > 0) or float32 (``SCALE`` < 0); a negative fourth word is a missing sample;
- more than 65,535 frames: the count is in ``TRIAL:ACTUAL_END_FIELD`` (two 16-bit words) or
  ``POINT:LONG_FRAMES``;
- ``ROTATION`` (C-Motion's extension): at its own ``DATA_START`` block, ``USED`` 4x4 float
  matrices (column-major) plus a reliability per frame and sub-frame (``RATIO``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

PROCESSORS = {84: "intel", 85: "dec", 86: "mips"}
BLOCK = 512
MAX_FRAMES = 50_000_000
MAX_RATE_HZ = 1_000_000.0


class C3DFormatError(Exception):
    """A file this reader cannot read. ``corrupt``: its structure is broken (other readers
    would only read garbage or crash); otherwise it may be a variant another reader knows."""

    def __init__(self, problem: str, corrupt: bool = True) -> None:
        self.problem, self.corrupt = problem, corrupt
        super().__init__(problem)


@dataclass
class C3DContent:
    """What a C3D holds, decoded. ``params``: group -> name -> value (a list of strings for
    char parameters, else a flat column-major numpy array); ``xyz`` (T, M, 3) in the file's
    units; ``residuals`` (T, M), negative where a sample is missing."""

    processor: str
    storage: str  # "float" or "integer"
    scale: float
    rate: float
    first_frame: int
    params: dict[str, dict[str, Any]]
    xyz: np.ndarray
    residuals: np.ndarray
    analog_per_frame: int = 0
    rotations: np.ndarray | None = None  # (T', K, 4, 4)
    reader: str = "touche"
    notes: list[str] = field(default_factory=list)

    def param(self, group: str, name: str) -> Any:
        return self.params.get(group, {}).get(name)


# --- numbers in the processor's formats --------------------------------------------------------
def decode_floats(raw: bytes | memoryview, proc: str) -> np.ndarray:
    """float64 values of 4-byte floats in the processor's format (VAX F for DEC)."""
    b = np.frombuffer(raw, np.uint8)
    b = b[: b.size - b.size % 4].reshape(-1, 4)
    with np.errstate(invalid="ignore"):  # a signalling NaN in a damaged file becomes a quiet one
        if proc == "mips":
            return b.view(">f4").reshape(-1).astype(np.float64)
        if proc == "dec":  # VAX F: words swapped, exponent bias 2 more than IEEE's
            return np.ascontiguousarray(b[:, [2, 3, 0, 1]]).view("<f4").reshape(-1).astype(np.float64) / 4.0
        return b.view("<f4").reshape(-1).astype(np.float64)


def _int16(raw: bytes | memoryview, proc: str) -> np.ndarray:
    return np.frombuffer(raw, ">i2" if proc == "mips" else "<i2")


def _s8(x: int) -> int:
    return x - 256 if x > 127 else x


# --- the header and the parameter section ------------------------------------------------------
def _header(data: memoryview, size: int) -> dict[str, Any]:
    if size < BLOCK or data[1] != 0x50:
        raise C3DFormatError("not a C3D file (no C3D header: byte 2 is not 0x50)")
    start = (data[0] - 1) * BLOCK
    if data[0] < 1 or start + 4 > size:
        raise C3DFormatError(f"the header puts the parameter section at block {data[0]}, outside the file")
    proc_byte = data[start + 3]
    if proc_byte not in PROCESSORS:
        raise C3DFormatError(
            f"corrupt parameter section (processor byte {proc_byte}; expected 84 Intel, 85 DEC or 86 MIPS)", corrupt=False
        )
    proc = PROCESSORS[proc_byte]
    w = _int16(data[:BLOCK], proc).astype(np.int64) % 65536  # header words are unsigned
    return {
        "processor": proc,
        "param_start": start,
        "param_blocks": int(data[start + 2]),
        "points": int(w[1]),
        "analog_per_frame": int(w[2]),
        "first_frame": int(w[3]),
        "last_frame": int(w[4]),
        "scale": float(decode_floats(data[12:16], proc)[0]),
        "data_start": int(w[8]),
        "rate": float(decode_floats(data[20:24], proc)[0]),
    }


def _parameters(data: memoryview, size: int, hdr: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Walk every record of the parameter section; groups by name, then parameters by name.

    A record's offset to the next one is trusted while it stays inside the section; an offset
    that points beyond it (seen in converted MIPS files, written in the wrong byte order) is
    replaced by the record's own length, so the walk never wanders into the point data."""
    proc, i = hdr["processor"], hdr["param_start"] + 4
    section_end = min(size, hdr["param_start"] + max(hdr["param_blocks"], 1) * BLOCK)
    groups: dict[int, str] = {}
    raw: list[tuple[int, str, Any]] = []
    for _ in range(200_000):
        if i + 2 > section_end:
            break  # the section is full: no terminating record, which is allowed
        n = abs(_s8(data[i]))
        if n == 0:
            break
        gid = _s8(data[i + 1])
        name = bytes(data[i + 2 : i + 2 + n])
        j = i + 2 + n
        if j + 2 > section_end or not all(32 < c < 127 for c in name):
            raise C3DFormatError(f"corrupt parameter section: unreadable parameter name at byte {i}")
        name_s = name.decode("ascii").upper()
        nxt = int(_int16(data[j : j + 2], proc)[0])
        trusted = 0 < nxt and j + nxt <= section_end
        end = j + nxt if trusted else j + _record_length(data, j + 2, section_end, gid, name_s)
        if gid < 0:
            groups.setdefault(-gid, name_s)
        elif gid > 0:
            raw.append((gid, name_s, _parameter_value(data, j + 2, end, proc, name_s)))
        if nxt == 0:
            break
        i = end
    else:
        raise C3DFormatError("corrupt parameter section: more than 200,000 records")
    params: dict[str, dict[str, Any]] = {g: {} for g in groups.values()}
    for gid, name_s, value in raw:
        if gid in groups:  # a parameter of a group that was never declared is dropped
            params[groups[gid]].setdefault(name_s, value)
    return params


def _record_length(data: memoryview, k: int, end: int, gid: int, name: str) -> int:
    """Bytes from a record's offset word to its end, from its own contents (description
    included); raises when that runs past ``end``."""
    if gid < 0:
        length = 2 + 1 + (data[k] if k < end else 0)
    else:
        nd = data[k + 1] if k + 1 < end else 0
        dims = list(data[k + 2 : k + 2 + nd])
        body = abs(_s8(data[k])) * (int(np.prod(dims, dtype=np.int64)) if nd else 1) if k < end else 0
        desc = k + 2 + nd + body
        length = 2 + 2 + nd + body + 1 + (data[desc] if desc < end else 0)
    if k - 2 + length > end:
        raise C3DFormatError(f"corrupt parameter section: record {name} runs past the end of the section")
    return length


def _parameter_value(data: memoryview, k: int, end: int, proc: str, name: str) -> Any:
    """The value of one parameter whose type byte is at ``k`` (its record ends at ``end``)."""
    if k + 2 > end:
        raise C3DFormatError(f"corrupt parameter section: parameter {name} is cut short")
    typ, nd = _s8(data[k]), data[k + 1]
    if typ not in (-1, 1, 2, 4):
        raise C3DFormatError(f"corrupt parameter section: parameter {name} has type {typ} (expected -1, 1, 2 or 4)")
    if k + 2 + nd > end:
        raise C3DFormatError(f"corrupt parameter section: parameter {name} has {nd} dimensions, more than its record holds")
    dims = list(data[k + 2 : k + 2 + nd])
    count = int(np.prod(dims, dtype=np.int64)) if nd else 1
    lo, hi = k + 2 + nd, k + 2 + nd + abs(typ) * count
    if hi > end:  # the dimensions claim more bytes than the record holds
        raise C3DFormatError(f"corrupt parameter section: parameter {name} claims {hi - lo} bytes, its record holds {max(end - lo, 0)}")
    body = data[lo:hi]
    if typ == -1:
        text = bytes(body).decode("latin-1")
        if nd <= 1:
            return [text.rstrip(" \x00")]
        width = dims[0]
        return [text[s : s + width].rstrip(" \x00") for s in range(0, len(text), width)] if width else []
    if typ == 1:
        return np.frombuffer(body, np.int8).astype(np.int64)
    if typ == 2:
        return _int16(body, proc).astype(np.int64)
    return decode_floats(body, proc)


# --- frames ------------------------------------------------------------------------------------
def _number(params: dict[str, dict[str, Any]], group: str, name: str) -> np.ndarray:
    v = params.get(group, {}).get(name)
    return np.asarray(v, dtype=np.float64).reshape(-1) if isinstance(v, np.ndarray) else np.zeros(0)


def trial_field(params: dict[str, dict[str, Any]], name: str) -> int | None:
    """``TRIAL:ACTUAL_START_FIELD`` / ``ACTUAL_END_FIELD``: a frame number stored as two 16-bit
    words (low, high); None when absent or not finite (a damaged file)."""
    v = _number(params, "TRIAL", name)
    if v.size < 2 or not np.isfinite(v[:2]).all():
        return None
    return int(v[0]) % 65536 + int(v[1]) % 65536 * 65536


def frame_count(params: dict[str, dict[str, Any]], header_frames: int) -> int:
    """Frames of the trial: the header's, unless ``TRIAL:ACTUAL_END_FIELD`` or
    ``POINT:LONG_FRAMES`` says more (files over 65,535 frames)."""
    n = header_frames
    end, start = trial_field(params, "ACTUAL_END_FIELD"), trial_field(params, "ACTUAL_START_FIELD")
    if end is not None:
        n = max(n, end - (1 if start is None else start) + 1)
    long = _number(params, "POINT", "LONG_FRAMES")
    if long.size and np.isfinite(long[0]):
        n = max(n, int(long[0]))
    return n


def residual_from_word(word: np.ndarray, scale: float) -> np.ndarray:
    """Residual from a point's fourth word: negative = missing; else one byte x |POINT:SCALE|.

    The byte is the one ezc3d decodes (the high byte of the 16-bit word), so that every reader
    path gives the same residuals; the ``c3d`` package decodes the other byte (its "cameras").
    """
    w = np.asarray(word, dtype=np.float64)
    iw = np.where(np.isfinite(w) & (np.abs(w) < 2.0**31), w, -1).astype(np.int64)  # no word is larger
    return np.where(iw < 0, -1.0, ((iw >> 8) & 0xFF) * abs(scale))


def read_points(path: str | os.PathLike, hdr: dict[str, Any], n_points: int, start: int, stop: int) -> tuple[np.ndarray, np.ndarray]:
    """Frames [start, stop) of the point block: XYZ (T, M, 3) and the fourth words (T, M).

    The block must hold those frames: the byte count is checked against the file first."""
    is_float = hdr["scale"] < 0
    size = 4 if is_float else 2
    frame_words = 4 * n_points + hdr["analog_per_frame"]
    offset = (hdr["data_start"] - 1) * BLOCK + start * frame_words * size
    count = stop - start
    need = count * frame_words * size
    have = os.path.getsize(path) - offset
    if hdr["data_start"] < 1 or need > have:
        frames = max(have, 0) // (frame_words * size) if frame_words else 0
        raise C3DFormatError(f"claims {stop:,} frames of {n_points} points but the point data holds {start + frames:,}")
    with open(path, "rb") as f:
        f.seek(offset)
        raw = f.read(need)
    if is_float:
        vals = decode_floats(raw, hdr["processor"]).reshape(count, frame_words)[:, : 4 * n_points]
        vals = vals.reshape(count, n_points, 4)
        return vals[..., :3], vals[..., 3]
    vals = _int16(raw, hdr["processor"]).reshape(count, frame_words)[:, : 4 * n_points].reshape(count, n_points, 4)
    return vals[..., :3].astype(np.float64) * abs(hdr["scale"]), vals[..., 3].astype(np.float64)


def _rotations(path: str | os.PathLike, size: int, hdr: dict[str, Any], params, frames: int) -> np.ndarray | None:
    """(frames x RATIO, USED, 4, 4) poses of the ROTATION block, or None without one."""
    used = _number(params, "ROTATION", "USED")
    ratio = _number(params, "ROTATION", "RATIO")
    start = _number(params, "ROTATION", "DATA_START")
    k = int(used[0]) if used.size else 0
    if k <= 0 or not start.size:
        return None
    r = int(ratio[0]) if ratio.size and ratio[0] >= 1 else 1
    n = frames * r * k * 17
    offset = (int(start[0]) - 1) * BLOCK
    if start[0] < 1 or offset + 4 * n > size:
        raise C3DFormatError(f"ROTATION claims {frames * r:,} frames of {k} poses, more than the file holds")
    with open(path, "rb") as f:
        f.seek(offset)
        raw = f.read(4 * n)
    vals = decode_floats(raw, hdr["processor"]).reshape(frames * r, k, 17)
    return np.swapaxes(vals[..., :16].reshape(frames * r, k, 4, 4), -1, -2)  # column-major 4x4


def _head(path: str | os.PathLike) -> memoryview:
    """The header and the parameter section (at most 255 blocks), read whole; the point and
    rotation blocks are read only once their sizes are checked."""
    size = os.path.getsize(path)
    with open(path, "rb") as f:
        head = f.read(BLOCK)
        if len(head) < BLOCK or head[1] != 0x50:
            raise C3DFormatError("not a C3D file (no C3D header: byte 2 is not 0x50)")
        f.seek(0)
        return memoryview(f.read(min(size, max((head[0] - 1) * BLOCK + 256 * BLOCK, 2 * BLOCK))))


def read_header(path: str | os.PathLike) -> dict[str, Any]:
    """The header's fields, decoded in the processor's byte order."""
    data = _head(path)
    return _header(data, len(data))


def parse_c3d(path: str | os.PathLike) -> C3DContent:
    """Read a whole C3D file (see the module docstring); raises :class:`C3DFormatError`."""
    path = Path(path)
    size = os.path.getsize(path)
    data = _head(path)
    hdr = _header(data, len(data))
    params = _parameters(data, len(data), hdr)
    n_points = hdr["points"]
    header_frames = hdr["last_frame"] - hdr["first_frame"] + 1 if hdr["last_frame"] >= hdr["first_frame"] else 0
    frames = frame_count(params, header_frames)
    if frames > MAX_FRAMES:
        raise C3DFormatError(f"claims {frames:,} frames: corrupt or absurd")
    rate = hdr["rate"]
    if not (np.isfinite(rate) and 0 < rate <= MAX_RATE_HZ):
        pr = _number(params, "POINT", "RATE")
        rate = float(pr[0]) if pr.size and np.isfinite(pr[0]) and 0 < pr[0] <= MAX_RATE_HZ else 0.0
    if not rate > 0:
        raise C3DFormatError("has no usable point rate (the header and POINT:RATE are 0, negative or absurd)", corrupt=False)
    rate = float(str(np.float32(rate)))  # the rate the writer meant: 59.94, not 59.939998626
    if not np.isfinite(hdr["scale"]) or hdr["scale"] == 0:
        raise C3DFormatError(f"POINT:SCALE in the header is {hdr['scale']}: cannot tell integer from float storage", corrupt=False)
    if 4 * n_points + hdr["analog_per_frame"] == 0:
        xyz, word = np.zeros((frames, 0, 3)), np.zeros((frames, 0))
    else:
        xyz, word = read_points(path, hdr, n_points, 0, frames)
    rot = _rotations(path, size, hdr, params, frames) if "ROTATION" in params else None
    first = trial_field(params, "ACTUAL_START_FIELD")
    first_frame = hdr["first_frame"] if first is None else first
    return C3DContent(
        processor=hdr["processor"],
        storage="float" if hdr["scale"] < 0 else "integer",
        scale=hdr["scale"],
        rate=float(rate),
        first_frame=first_frame,
        params=params,
        xyz=xyz,
        residuals=residual_from_word(word, hdr["scale"]),
        analog_per_frame=hdr["analog_per_frame"],
        rotations=rot,
    )
