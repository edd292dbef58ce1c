"""Vicon Nexus CSV exports: the "Trajectories" (and "Model Outputs") sections as ``Markers``.

A section is a title line (``Trajectories``), a rate line, a label row (``Subject:Marker`` every
third column after ``Frame,Sub Frame``), a component row (``X,Y,Z``), a units row (``mm``), then
one row per sample until a blank line. Sections are found by their title, never by position.
Empty cells are gaps. Frame numbers are 1-based and a cropped trial starts at its first cropped
frame (kept as ``first_frame``); a row lands at ``(Frame - first) * subframes + Sub Frame``.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np

from collector.mocap.c3d import MocapReadError
from collector.mocap.markers import UNIT_SCALE_TO_M, Markers

TRAJECTORIES = "Trajectories"
MODEL_OUTPUTS = "Model Outputs"
MAX_ROWS = 50_000_000


def _sections(rows: list[list[str]]) -> dict[str, int]:
    """Title -> row index of each section (a row whose only non-empty cell is the first)."""
    out: dict[str, int] = {}
    for i, row in enumerate(rows):
        cells = [c.strip() for c in row]
        if cells and cells[0] and not any(cells[1:]) and not _is_number(cells[0]):
            if i + 1 < len(rows) and rows[i + 1] and _is_number(rows[i + 1][0].strip()):
                out.setdefault(cells[0], i)
    return out


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _parse_section(path: Path, rows: list[list[str]], start: int, title: str) -> tuple[float, list[str], list[str], np.ndarray, np.ndarray]:
    """(rate, labels, units per label, frame-sub index (N, 2), values (N, 3L))."""
    try:
        rate = float(rows[start + 1][0])
        label_row, comp_row, unit_row = rows[start + 2], rows[start + 3], rows[start + 4]
    except (IndexError, ValueError):
        raise MocapReadError(path, f"section {title!r} is truncated before its header rows") from None
    if not rate > 0:
        raise MocapReadError(path, f"section {title!r} has rate {rate}")
    if len(comp_row) < 2 or comp_row[0].strip() != "Frame":
        raise MocapReadError(path, f"section {title!r}: expected 'Frame,Sub Frame,X,Y,Z...' on row {start + 4}")
    # labels: every non-empty cell of the label row starts a 3-column group (X, Y, Z)
    labels: list[str] = []
    cols: list[int] = []
    for c in range(2, len(label_row)):
        name = label_row[c].strip()
        if name:
            labels.append(name)
            cols.append(c)
    units = []
    for c in cols:
        if c >= len(comp_row) or not comp_row[c].strip():
            raise MocapReadError(path, f"section {title!r}: label {label_row[c]!r} has no X,Y,Z columns")
        units.append(unit_row[c].strip() if c < len(unit_row) else "")
    data_rows = []
    for r in rows[start + 5:]:
        if not r or not any(x.strip() for x in r):
            break
        data_rows.append(r)
        if len(data_rows) > MAX_ROWS:
            raise MocapReadError(path, f"section {title!r} has more than {MAX_ROWS:,} rows")
    n = len(data_rows)
    width = 2 + 3 * len(cols) if not cols else max(cols) + 3
    take = [c + a for c in cols for a in range(3)]
    nan = float("nan")
    try:
        # fast path: every row converted at once (empty cells are gaps)
        grid = [(r + [""] * (width - len(r))) if len(r) < width else r for r in data_rows]
        idx = np.array([[int(float(r[0])), int(float(r[1])) if r[1].strip() else 0] for r in grid], dtype=np.int64).reshape(n, 2)
        vals = np.array([[float(r[j]) if r[j].strip() else nan for j in take] for r in grid], dtype=np.float64).reshape(n, len(take))
    except ValueError:
        _raise_first_bad_cell(path, title, start, data_rows, take)
        raise  # not reached
    return rate, labels, units, idx, vals


def _raise_first_bad_cell(path: Path, title: str, start: int, rows: list[list[str]], take: list[int]) -> None:
    for i, r in enumerate(rows):
        for j in [0, 1] + take:
            cell = r[j].strip() if j < len(r) else ""
            if j == 1 and not cell:
                continue
            if cell or j == 0:
                try:
                    float(cell)
                except ValueError:
                    what = "frame" if j == 0 else "cell"
                    raise MocapReadError(path, f"section {title!r}, row {start + 6 + i}: {what} {cell!r} is not a number") from None
    raise MocapReadError(path, f"section {title!r} holds a value that is not a number")


def _place(idx: np.ndarray, vals: np.ndarray, n_labels: int) -> tuple[np.ndarray, int, int]:
    """Rows into a (T, L, 3) grid by frame and sub-frame; returns grid, first frame, subframes."""
    if idx.shape[0] == 0:
        return np.zeros((0, n_labels, 3)), 1, 1
    first = int(idx[:, 0].min())
    n_sub = int(idx[:, 1].max()) + 1
    slot = (idx[:, 0] - first) * n_sub + idx[:, 1]
    T = int(slot.max()) + 1
    grid = np.full((T, n_labels * 3), np.nan)
    grid[slot] = vals
    return grid.reshape(T, n_labels, 3), first, n_sub


def read_nexus_csv(path: str | os.PathLike, section: str = TRAJECTORIES) -> Markers:
    """The ``Trajectories`` section as markers; ``Model Outputs`` (if present) as model outputs."""
    path = Path(path)
    if path.is_dir():
        raise MocapReadError(path, "is a directory, not a Nexus CSV file")
    try:
        with open(path, newline="", encoding="utf-8-sig", errors="replace") as f:
            rows = list(csv.reader(f))
    except csv.Error as e:
        raise MocapReadError(path, f"not a readable CSV ({e})") from None
    found = _sections(rows)
    if section not in found:
        have = ", ".join(found) or "none"
        raise MocapReadError(path, f"no {section!r} section (sections found: {have}); is this a Nexus CSV export?")
    rate, labels, units, idx, vals = _parse_section(path, rows, found[section], section)
    unit = (units[0] if units else "mm").lower() or "mm"
    if unit not in UNIT_SCALE_TO_M:
        raise MocapReadError(path, f"section {section!r} has units {unit!r}; expected one of {', '.join(UNIT_SCALE_TO_M)}")
    scale = np.array([UNIT_SCALE_TO_M.get(u.lower() or unit, 1.0) / UNIT_SCALE_TO_M[unit] for u in units])
    pos, first, n_sub = _place(idx, vals, len(labels))
    pos = pos * scale[None, :, None]  # markers in other units than the first: to the first's
    outputs, types = {}, {}
    if MODEL_OUTPUTS in found and section == TRAJECTORIES:
        mrate, mlabels, munits, midx, mvals = _parse_section(path, rows, found[MODEL_OUTPUTS], MODEL_OUTPUTS)
        mpos, mfirst, _ = _place(midx, mvals, len(mlabels))
        if mrate == rate:
            T = pos.shape[0]
            grid = np.full((T, len(mlabels), 3), np.nan)
            off = mfirst - first
            lo, hi = max(0, off), min(T, off + mpos.shape[0])
            if hi > lo:
                grid[lo:hi] = mpos[lo - off:hi - off]
            for k, lab in enumerate(mlabels):
                outputs[lab] = grid[:, k]
                u = munits[k].lower()
                types[lab] = "angles" if u in ("deg", "rad") else "forces" if u.endswith("n") and "m" not in u else "model"
    return Markers(
        positions=pos,
        labels=tuple(labels),
        rate=rate,
        units=unit,
        first_frame=first,
        model_outputs=outputs,
        model_output_types=types,
        source=str(path),
        meta={"reader": "nexus-csv", "subframes": n_sub, "sections": list(found)},
    )
