"""Shared-memory rings of fixed-layout rows: one writer process, one reader process.

A :class:`RingLayout` declares, once, the columns of a row (name and width, float64) and the
named status slots. :class:`SharedRing` maps one block (a file in ``/dev/shm`` where there is
one) laid out as::

    header (8 x int64: magic, rows, width, n_status, count, layout fingerprint, -, -)
    status (n_status x float64)
    rows   (rows x width float64), written round-robin

The writer fills rows, then publishes the new row count; the reader copies the rows below the
count it read first, so it never sees a half-written row unless it falls a whole ring behind
(``rows`` is sized for seconds of data while readers poll many times a second). Status slots
are single float64 words, each written and read whole.
"""

from __future__ import annotations

import os
import tempfile
import weakref
import zlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from touche import ToucheError

_MAGIC = 0x70C8E2
_HEADER = 8  # int64 words
_COUNT = 4  # header word holding the number of rows written so far
_IDENTITY = [0, 1, 2, 3, 5]  # magic, rows, width, status slots, layout fingerprint


class RingError(ToucheError):
    pass


@dataclass(frozen=True)
class RingLayout:
    """The columns of a row, in order, as ``(name, width)``, and the names of the status slots."""

    columns: tuple[tuple[str, int], ...]
    status: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        names = [n for n, _ in self.columns]
        if len(set(names)) != len(names) or len(set(self.status)) != len(self.status):
            raise ValueError("ring column and status names must be unique")
        if any(int(w) < 1 for _, w in self.columns):
            raise ValueError("ring columns need a width of at least 1")

    @property
    def width(self) -> int:
        return sum(int(w) for _, w in self.columns)

    @property
    def slices(self) -> dict[str, slice]:
        out, o = {}, 0
        for name, w in self.columns:
            out[name] = slice(o, o + int(w))
            o += int(w)
        return out

    @property
    def fingerprint(self) -> int:
        """A checksum of the names and widths: a reader with another layout refuses the ring."""
        return zlib.crc32(repr((self.columns, self.status)).encode())

    def nbytes(self, rows: int) -> int:
        return 8 * (_HEADER + len(self.status) + int(rows) * self.width)


def ring_dir() -> Path:
    """``/dev/shm`` where it is writable (memory, never the disk), else the temporary folder."""
    shm = Path("/dev/shm")
    return shm if shm.is_dir() and os.access(shm, os.W_OK) else Path(tempfile.gettempdir())


def new_ring_path(prefix: str) -> Path:
    """A fresh, unique file name for a ring (created exclusively by :class:`SharedRing`)."""
    fd, name = tempfile.mkstemp(prefix=f"touche-{prefix}-", suffix=".ring", dir=ring_dir())
    os.close(fd)
    os.unlink(name)
    return Path(name)


class SharedRing:
    """The mapped block of one :class:`RingLayout`.

    ``create=True`` makes the file (exclusively) and owns it: it is removed by :meth:`unlink`, or
    when the owner is dropped. A process that attached keeps its mapping after the file has gone.
    """

    def __init__(self, path: str | os.PathLike, layout: RingLayout, rows: int, *, create: bool = False) -> None:
        self.path = Path(path)
        self.layout = layout
        self.rows = int(rows)
        if self.rows < 1:
            raise ValueError("a ring needs at least one row")
        size = layout.nbytes(self.rows)
        if create:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o600)
            try:
                os.ftruncate(fd, size)
            finally:
                os.close(fd)
            weakref.finalize(self, _remove, self.path)
        elif not self.path.is_file() or self.path.stat().st_size != size:
            raise RingError(f"{self.path}: not a ring of {self.rows} rows of this layout")
        self._mm = np.memmap(self.path, dtype=np.uint8, mode="r+", shape=(size,))
        o = _HEADER * 8
        self.header = self._mm[:o].view(np.int64)
        self.status_words = self._mm[o : o + 8 * len(layout.status)].view(np.float64)
        o += 8 * len(layout.status)
        self.data = self._mm[o:].view(np.float64).reshape(self.rows, layout.width)
        self._slices = layout.slices
        self._status_index = {name: i for i, name in enumerate(layout.status)}
        identity = (_MAGIC, self.rows, layout.width, len(layout.status), layout.fingerprint)
        if create:
            self.header[_IDENTITY] = identity
        elif tuple(int(x) for x in self.header[_IDENTITY]) != identity:
            raise RingError(f"{self.path}: not a ring of {self.rows} rows of this layout")

    # --- writer side ---------------------------------------------------------------------------
    def write(self, i0: int, columns: Mapping[str, np.ndarray]) -> None:
        """Rows ``i0 .. i0 + k - 1`` from one array per column (k rows each), then publish them.

        Columns the layout does not name are ignored; a column left out keeps the ring's old
        values (zeros at first).
        """
        first = next(iter(columns.values()))
        k = len(first)
        idx = (int(i0) + np.arange(k)) % self.rows
        for name, sl in self._slices.items():
            if name in columns:
                self.data[idx, sl] = np.asarray(columns[name], dtype=np.float64).reshape(k, sl.stop - sl.start)
        self.header[_COUNT] = int(i0) + k  # publish after the rows

    def set_status(self, **values: float) -> None:
        for name, v in values.items():
            self.status_words[self._status_index[name]] = v

    # --- reader side ---------------------------------------------------------------------------
    @property
    def count(self) -> int:
        """Rows written so far (the ring keeps the last ``rows`` of them)."""
        return int(self.header[_COUNT])

    def status(self) -> dict[str, float]:
        s = self.status_words.copy()
        return {name: float(s[i]) for name, i in self._status_index.items()}

    def get(self, name: str) -> float:
        return float(self.status_words[self._status_index[name]])

    def latest(self, n: int) -> dict[str, np.ndarray]:
        """The last ``n`` rows (fewer at the start), oldest first, by column; width-1 columns 1-D."""
        count = self.count
        n = int(max(0, min(n, count, self.rows)))
        block = self.data[(count - n + np.arange(n)) % self.rows].copy()
        return {name: block[:, sl] if sl.stop - sl.start > 1 else block[:, sl.start] for name, sl in self._slices.items()}

    def close(self) -> None:
        mm = getattr(self, "_mm", None)
        if mm is not None:
            self.header = self.status_words = self.data = None
            mm._mmap.close()
            self._mm = None

    def unlink(self) -> None:
        self.close()
        _remove(self.path)


def _remove(path: Path) -> None:
    path.unlink(missing_ok=True)
