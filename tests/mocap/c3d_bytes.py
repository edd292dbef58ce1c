"""C3D files built byte by byte (Intel processor, float storage), for the readers' edge cases.

Every parameter is given exactly as it goes into the file: its type (-1 char, 1 byte, 2 int16,
4 float) and its dimensions, so that scalars (no dimensions), zero dimensions, duplicate
labels and damaged records can be written on purpose.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

import numpy as np

GROUPS = {"POINT": 1, "ANALOG": 2, "TRIAL": 3, "SUBJECTS": 4, "ROTATION": 5, "PROCESSING": 6}


@dataclass
class Param:
    group: str
    name: str
    type: int
    dims: tuple[int, ...]
    data: bytes


def chars(group: str, name: str, values: list[str], width: int | None = None) -> Param:
    w = width or max([len(v) for v in values] + [1])
    body = b"".join(v.ljust(w).encode("ascii") for v in values)
    return Param(group, name, -1, (w, len(values)), body)


def floats(group: str, name: str, values, dims: tuple[int, ...] | None = None) -> Param:
    v = np.asarray(values, dtype="<f4").reshape(-1)
    return Param(group, name, 4, (v.size,) if dims is None else dims, v.tobytes())


def ints(group: str, name: str, values, dims: tuple[int, ...] | None = None) -> Param:
    v = np.asarray(values, dtype="<i2").reshape(-1)
    return Param(group, name, 2, (v.size,) if dims is None else dims, v.tobytes())


def _record(name: str, gid: int, body: bytes, last: bool) -> bytes:
    n = name.encode("ascii")
    return struct.pack("<bb", len(n), gid) + n + struct.pack("<h", 0 if last else 2 + len(body)) + body


def parameter_section(params: list[Param], processor: int = 84) -> bytearray:
    records = []
    for g, gid in GROUPS.items():
        if any(p.group == g for p in params):
            records.append((g, -gid, b"\x00"))
    for p in params:
        body = struct.pack("<bB", p.type, len(p.dims)) + bytes(p.dims) + p.data + b"\x00"
        records.append((p.name, GROUPS[p.group], body))
    out = bytearray()
    for k, (name, gid, body) in enumerate(records):
        out += _record(name, gid, body, last=k == len(records) - 1)
    blocks = (4 + len(out)) // 512 + 1
    head = bytearray([1, 0x50, blocks, processor])
    section = head + out
    return section + bytearray(blocks * 512 - len(section))


@dataclass
class C3D:
    """A float C3D: points (T, M, 3) in mm with NaN gaps, optional analog channels."""

    points: np.ndarray
    labels: list[str]
    rate: float = 100.0
    analog: np.ndarray | None = None  # (T, channels x per-frame samples)
    extra: list[Param] = field(default_factory=list)
    scalar_used: bool = False  # POINT:USED / FRAMES written with no dimensions
    header_last_frame: int | None = None
    labels_param: bool = True

    def params(self, data_start: int) -> list[Param]:
        T, M = self.points.shape[:2]
        dims = () if self.scalar_used else (1,)
        ps = [
            ints("POINT", "USED", [M], dims),
            floats("POINT", "SCALE", [-1.0], dims),
            floats("POINT", "RATE", [self.rate], dims),
            ints("POINT", "DATA_START", [data_start], dims),
            ints("POINT", "FRAMES", [min(T, 32767)], dims),
            chars("POINT", "UNITS", ["mm"]),
        ]
        if self.labels_param and M:
            ps.append(chars("POINT", "LABELS", self.labels))
        n_an = 0 if self.analog is None else self.analog.shape[1]
        ps += [ints("ANALOG", "USED", [n_an], dims), floats("ANALOG", "RATE", [self.rate], dims)]
        return ps + list(self.extra)

    def to_bytes(self) -> bytes:
        T, M = self.points.shape[:2]
        # the parameter section's size does not depend on DATA_START's value
        section = parameter_section(self.params(0))
        data_start = 2 + len(section) // 512
        section = parameter_section(self.params(data_start))
        n_an = 0 if self.analog is None else self.analog.shape[1]
        last = T if self.header_last_frame is None else self.header_last_frame
        header = bytearray(512)
        header[0], header[1] = 2, 0x50
        struct.pack_into("<HHHHHf", header, 2, M, n_an, 1, min(last, 65535), 0, -1.0)
        struct.pack_into("<HHf", header, 16, data_start, 1, self.rate)
        pts = np.zeros((T, M, 4), dtype="<f4")
        missing = np.isnan(self.points).any(axis=2)
        pts[..., :3] = np.where(missing[..., None], 0.0, self.points)
        pts[..., 3] = np.where(missing, -1.0, 0.0)
        frames = pts.reshape(T, 4 * M)
        if n_an:
            frames = np.concatenate([frames, self.analog.astype("<f4")], axis=1)
        return bytes(header) + bytes(section) + frames.astype("<f4").tobytes()

    def write(self, path) -> None:
        path.write_bytes(self.to_bytes())


def find_record(data: bytes, name: str) -> int:
    """Byte offset of the first parameter record named ``name`` (its name-length byte)."""
    i = data.index(name.encode("ascii"), 512)
    return i - 2
