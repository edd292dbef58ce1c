"""Vicon Nexus CSV exports: the "Trajectories" (and "Model Outputs") sections as ``Markers``.

A section is a title line (``Trajectories``), a rate line, a label row (``Subject:Marker`` every
third column after ``Frame,Sub Frame``), a component row (``X,Y,Z``), a units row (``mm``), then
one row per sample until a blank line. Sections are found by their title, never by position.
Empty cells are gaps. Frame numbers are 1-based and a cropped trial starts at its first cropped
frame (kept as ``first_frame``); a row lands at ``(Frame - first) * subframes + Sub Frame``.

The file is read once, row by row: only the wanted sections' numbers are kept, converted as
they come. Every size is tied to the rows really present: rows must come in frame order
without repeats, the frames they span may be at most twice the rows (a few dropped rows are
gaps; a frame number of 10^12 is not), sub-frames at most ``max_subframes``, cells at most
``max_csv_cells``; rates must lie in 1..10000 Hz and coordinates be finite, within ±1e9.
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from collector.mocap.c3d import MocapReadError
from collector.mocap.markers import UNIT_SCALE_TO_M, Markers
from touche.data.limits import hint, limit
from touche.data.names import printable
from touche.data.schema import FPS_RANGE

TRAJECTORIES = "Trajectories"
MODEL_OUTPUTS = "Model Outputs"
MAX_COORDINATE = 1e9  # any unit: beyond it a cell is damage, not a position
MAX_FRAME_NUMBER = 10**12
_BLOCK_ROWS = 4096
_NAN = float("nan")


@dataclass
class _Section:
    """One section being read: its header rows, then its numbers in blocks."""

    title: str
    line: int  # 1-based line of the title
    header: list[list[str]] = field(default_factory=list)  # rate, labels, components, units
    take: list[int] = field(default_factory=list)  # the X, Y, Z columns of every label
    width: int = 2  # cells a data row needs (shorter rows are padded with gaps)
    labels: list[str] = field(default_factory=list)
    units: list[str] = field(default_factory=list)
    rate: float = 0.0
    idx: list[np.ndarray] = field(default_factory=list)  # (n, 2) frame, sub-frame
    vals: list[np.ndarray] = field(default_factory=list)  # (n, 3L)
    pending: list[tuple[int, int, int, list[float]]] = field(default_factory=list)  # line, frame, sub, values
    rows: int = 0

    def flush(self, path: Path) -> None:
        """The pending rows as one block, once every value is known to be a finite coordinate."""
        if not self.pending:
            return
        vals = np.array([v for *_, v in self.pending], dtype=np.float64).reshape(-1, len(self.take))
        bad = ~(np.isnan(vals) | (np.abs(vals) <= MAX_COORDINATE))  # NaN text is a gap, like an empty cell
        if np.any(bad):
            r, c = (int(x[0]) for x in np.nonzero(bad))
            raise MocapReadError(path, f"section {printable(self.title)!r}, line {self.pending[r][0]}: cell {vals[r, c]!r} "
                                       f"is not a finite coordinate within ±{MAX_COORDINATE:g}")
        self.idx.append(np.array([(f, s) for _, f, s, _ in self.pending], dtype=np.int64).reshape(-1, 2))
        self.vals.append(vals)
        self.pending.clear()


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _is_title(row: list[str]) -> bool:
    cells = [c.strip() for c in row]
    return bool(cells and cells[0] and not any(cells[1:]) and not _is_number(cells[0]))


def _start_data(path: Path, sec: _Section) -> None:
    """Parse the four header rows (rate, labels, components, units) of a wanted section."""
    rate_row, label_row, comp_row, unit_row = sec.header
    title = printable(sec.title)
    rate = float(rate_row[0])
    if not (np.isfinite(rate) and FPS_RANGE[0] <= rate <= FPS_RANGE[1]):
        raise MocapReadError(path, f"section {title!r} has rate {printable(rate_row[0])!r} (expected {FPS_RANGE[0]:g}..{FPS_RANGE[1]:g} Hz)")
    if len(comp_row) < 2 or comp_row[0].strip() != "Frame":
        raise MocapReadError(path, f"section {title!r}: expected 'Frame,Sub Frame,X,Y,Z...' on line {sec.line + 3}")
    for c in range(2, len(label_row)):
        name = label_row[c].strip()
        if not name:
            continue
        if c + 2 >= len(comp_row) or not comp_row[c].strip():
            raise MocapReadError(path, f"section {title!r}: label {printable(name)!r} has no X,Y,Z columns")
        sec.labels.append(name)
        sec.units.append(unit_row[c].strip() if c < len(unit_row) else "")
        sec.take += [c, c + 1, c + 2]
    sec.rate = rate
    sec.width = max(sec.take, default=1) + 1


def _bad_cell(path: Path, sec: _Section, line: int, row: list[str]) -> MocapReadError:
    for j in sec.take:
        text = row[j].strip()
        if text and not _is_number(text):
            return MocapReadError(path, f"section {printable(sec.title)!r}, line {line}: cell {printable(text)[:40]!r} "
                                        "is not a number (gaps are empty cells)")
    return MocapReadError(path, f"section {printable(sec.title)!r}, line {line}: a cell is not a number")


def _frame(path: Path, sec: _Section, line: int, text: str, what: str, hi: int) -> int:
    text = text.strip()
    try:
        value = float(text) if text or what == "frame" else 0.0
    except ValueError:
        value = None
    if value is None or not (np.isfinite(value) and value == int(value) and 0 <= value <= hi):
        raise MocapReadError(path, f"section {printable(sec.title)!r}, line {line}: {what} {printable(text)[:40]!r} "
                                   f"is not a number (a whole number in 0..{hi:,})")
    return int(value)


def _add_row(path: Path, sec: _Section, line: int, row: list[str]) -> None:
    sec.rows += 1
    if sec.rows * max(1, len(sec.take)) > limit("max_csv_cells"):
        raise MocapReadError(path, f"section {printable(sec.title)!r} has more cells than allowed ({hint('max_csv_cells')})")
    row = row if len(row) >= sec.width else row + [""] * (sec.width - len(row))
    frame = _frame(path, sec, line, row[0], "frame", MAX_FRAME_NUMBER)
    sub = _frame(path, sec, line, row[1], "sub frame", limit("max_subframes") - 1)
    try:
        values = [float(row[j]) if row[j].strip() else _NAN for j in sec.take]
    except ValueError:
        raise _bad_cell(path, sec, line, row) from None
    sec.pending.append((line, frame, sub, values))
    if len(sec.pending) >= _BLOCK_ROWS:
        sec.flush(path)


def _scan(path: Path, wanted: tuple[str, ...]) -> tuple[list[str], dict[str, _Section]]:
    """Titles of every section in file order, and the wanted sections read."""
    titles: list[str] = []
    read: dict[str, _Section] = {}
    candidate: tuple[int, str] | None = None  # a title line waiting for its rate line
    current: _Section | None = None
    with open(path, newline="", encoding="utf-8-sig", errors="replace") as f:
        for line, row in enumerate(csv.reader(f), start=1):
            if current is not None:
                if len(current.header) < 4:
                    current.header.append(row)
                    if len(current.header) == 4:
                        _start_data(path, current)
                    continue
                if not row or not any(x.strip() for x in row):
                    current.flush(path)
                    current = None
                    continue
                _add_row(path, current, line, row)
                continue
            if candidate is not None and row and _is_number(row[0].strip()):
                title = candidate[1]
                titles.append(title)
                if title in wanted and title not in read:
                    current = read[title] = _Section(title, candidate[0], header=[row])
            candidate = (line, row[0].strip()) if _is_title(row) else None
    if current is not None:
        if len(current.header) < 4:
            raise MocapReadError(path, f"section {printable(current.title)!r} is truncated before its header rows")
        current.flush(path)
    return titles, read


def _place(path: Path, sec: _Section) -> tuple[np.ndarray, int, int]:
    """Rows into a (T, L, 3) grid by frame and sub-frame; returns grid, first frame, subframes."""
    n_labels = len(sec.labels)
    if not sec.idx:
        return np.zeros((0, n_labels, 3)), 1, 1
    idx = np.concatenate(sec.idx)
    first = int(idx[:, 0].min())
    n_sub = int(idx[:, 1].max()) + 1
    slot = (idx[:, 0] - first) * n_sub + idx[:, 1]
    if np.any(np.diff(slot) <= 0):
        i = int(np.flatnonzero(np.diff(slot) <= 0)[0]) + 1
        raise MocapReadError(path, f"section {printable(sec.title)!r}: row {i + 1} repeats a frame or goes back in time "
                                   f"(frame {idx[i, 0]}, sub frame {idx[i, 1]})")
    T = int(slot[-1]) + 1
    if T > 2 * len(slot):
        raise MocapReadError(path, f"section {printable(sec.title)!r}: frame numbers span {T:,} samples "
                                   f"but only {len(slot):,} rows are there")
    grid = np.full((T, n_labels * 3), np.nan)
    grid[slot] = np.concatenate(sec.vals)
    return grid.reshape(T, n_labels, 3), first, n_sub


def _read_checked(path: Path, section: str) -> tuple[list[str], dict[str, _Section]]:
    if path.is_dir():
        raise MocapReadError(path, "is a directory, not a Nexus CSV file")
    size = path.stat().st_size
    if size > limit("max_motion_file_bytes"):
        raise MocapReadError(path, f"is {size:,} bytes ({hint('max_motion_file_bytes')})")
    try:
        return _scan(path, (section, MODEL_OUTPUTS) if section == TRAJECTORIES else (section,))
    except csv.Error as e:
        raise MocapReadError(path, f"not a readable CSV ({printable(e)})") from None
    except (IndexError, ValueError):
        raise MocapReadError(path, "a section header is incomplete (rate, labels, components or units row)") from None


def read_nexus_csv(path: str | os.PathLike, section: str = TRAJECTORIES) -> Markers:
    """The ``Trajectories`` section as markers; ``Model Outputs`` (if present) as model outputs."""
    path = Path(path)
    titles, read = _read_checked(path, section)
    if section not in read:
        have = ", ".join(printable(t) for t in titles) or "none"
        raise MocapReadError(path, f"no {section!r} section (sections found: {have}); is this a Nexus CSV export?")
    sec = read[section]
    unit = (sec.units[0] if sec.units else "mm").lower() or "mm"
    for label, u in zip(sec.labels, sec.units):
        if (u.lower() or unit) not in UNIT_SCALE_TO_M:
            raise MocapReadError(path, f"section {section!r}: label {printable(label)!r} has units {printable(u)!r}; "
                                       f"expected one of {', '.join(UNIT_SCALE_TO_M)}")
    scale = np.array([UNIT_SCALE_TO_M[u.lower() or unit] / UNIT_SCALE_TO_M[unit] for u in sec.units])
    pos, first, n_sub = _place(path, sec)
    pos = pos * scale[None, :, None]  # markers in other units than the first: to the first's
    outputs, types = _model_outputs(path, read.get(MODEL_OUTPUTS) if section == TRAJECTORIES else None, sec.rate, first, pos.shape[0])
    return Markers(
        positions=pos,
        labels=tuple(sec.labels),
        rate=sec.rate,
        units=unit,
        first_frame=first,
        model_outputs=outputs,
        model_output_types=types,
        source=str(path),
        meta={"reader": "nexus-csv", "subframes": n_sub, "sections": titles},
    )


def _model_outputs(path: Path, sec: _Section | None, rate: float, first: int, T: int) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """The Model Outputs section on the trajectories' frames (when its rate is theirs)."""
    outputs: dict[str, np.ndarray] = {}
    types: dict[str, str] = {}
    if sec is None or sec.rate != rate:
        return outputs, types
    mpos, mfirst, _ = _place(path, sec)
    grid = np.full((T, len(sec.labels), 3), np.nan)
    off = mfirst - first
    lo, hi = max(0, off), min(T, off + mpos.shape[0])
    if hi > lo:
        grid[lo:hi] = mpos[lo - off:hi - off]
    for k, lab in enumerate(sec.labels):
        outputs[lab] = grid[:, k]
        u = sec.units[k].lower()
        types[lab] = "angles" if u in ("deg", "rad") else "forces" if u.endswith("n") and "m" not in u else "model"
    return outputs, types
