"""Undoable edits over a gestures or mocap file, with an audit log kept in the file.

``EditSession`` opens a file read-only and keeps, per stream, only what edits change: the
segment table, the hand-edited progress curves, the stream flags and the trim range. Frames
are read from the file on demand (``read``), so a 10-hour stream opens at once. Every edit is
an ``Edit`` made of small reversible operations (a *splice* of segment rows, a change of stream
flags, a trim); ``undo``/``redo`` walk the history. ``save`` writes the changes, the derived
``label``/``progress`` and the audit entries through ``Dataset.edit`` (a temporary copy moved
over the file in one rename), so a crash or a kill during save leaves the previous version.

Audit log (``docs/labeler.md``): ``/audit`` is a 1-D dataset of UTF-8 strings, one JSON object
per line: ``time``, ``user``, ``action`` (``do``, ``undo``, ``redo``, ``save``), ``command``,
``stream`` and ``params``.

Coordinates: frames of a stream are counted from its first kept frame (after a trim); segment
``stop`` is exclusive as in the schema. Hand-edited progress is kept monotonic from 0 to 1 and
marks the stream ``progress_edited`` (see ``touche.data.gestures.progress_problem``).
"""

from __future__ import annotations

import datetime as _dt
import getpass
import json
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from touche import ToucheError
from touche.data import CLASSES, SEGMENT_DTYPE, Dataset, SegmentFlag
from touche.data.atomic import commit, temp_path_for
from touche.data.gestures import PROGRESS_EDITED_ATTR

AUDIT = "audit"
STREAM_FLAGS_ATTR = "flags"  # JSON list of stream flags; "bad" marks a stream or clip bad
BAD = "bad"
WRITE_CHUNK = 1 << 20
_GESTURE_FRAME_FIELDS = ("t", "head", "left", "right", "tracked", "button", "label", "progress", "frame_flags")
_CLIP_FRAME_FIELDS = ("t", "joint_pos", "joint_rot", "sword", "opponent_sword")


class EditError(ToucheError):
    """An edit that cannot be made (out of range, overlapping, wrong kind of file)."""


def now_iso() -> str:
    return _dt.datetime.now(_dt.UTC).astimezone().isoformat(timespec="seconds")


def _user() -> str:
    try:
        return getpass.getuser()
    except (KeyError, OSError):
        return "unknown"


def rows_to_list(rows: np.ndarray) -> list[list[int]]:
    return [[int(r["start"]), int(r["stop"]), int(r["label"]), int(r["prompted"]), int(r["flags"])] for r in rows]


def monotonic_curve(values: np.ndarray) -> np.ndarray:
    """A progress curve kept monotonic from 0 to 1: clipped, made non-decreasing, ends pinned."""
    c = np.clip(np.asarray(values, dtype=np.float64).reshape(-1), 0.0, 1.0)
    if c.size == 0:
        return c.astype(np.float32)
    c = np.maximum.accumulate(c)
    c[-1] = 1.0
    if c.size > 1:
        c[0] = 0.0
    return c.astype(np.float32)


def _class(label: int | str) -> int:
    if isinstance(label, str) and label in CLASSES:
        return CLASSES.index(label)
    try:
        cls = int(label)
    except (TypeError, ValueError):
        cls = -1
    if not 1 <= cls < len(CLASSES):
        raise EditError(f"class must be one of {', '.join(CLASSES[1:])}, not {label!r}")
    return cls


def _is_linear(curve: np.ndarray) -> bool:
    n = curve.shape[0]
    ref = np.arange(n, dtype=np.float64) / (n - 1) if n > 1 else np.ones(1)
    return bool(np.allclose(curve, ref, atol=1e-5))


@dataclass
class StreamState:
    """What the edits of one stream (or clip) have changed, in current frame coordinates."""

    name: str
    fps: float
    file_frames: int
    offset: int = 0  # first frame of the file that is kept (trim)
    n_frames: int = 0  # frames kept
    segments: np.ndarray = field(default_factory=lambda: np.zeros(0, SEGMENT_DTYPE))
    curves: dict[int, np.ndarray] = field(default_factory=dict)  # segment start -> progress
    flags: tuple[str, ...] = ()
    attrs: dict[str, Any] = field(default_factory=dict)  # the file's attributes, for display

    @property
    def duration(self) -> float:
        return self.n_frames / self.fps if self.fps else 0.0


# --- reversible operations -----------------------------------------------------------------
@dataclass
class _Splice:
    """Replace ``old`` rows at ``index`` with ``new`` rows, and their progress curves."""

    stream: str
    index: int
    old: np.ndarray
    new: np.ndarray
    old_curves: dict[int, np.ndarray]
    new_curves: dict[int, np.ndarray]

    def apply(self, st: StreamState, forward: bool = True) -> None:
        old, new = (self.old, self.new) if forward else (self.new, self.old)
        oc, nc = (self.old_curves, self.new_curves) if forward else (self.new_curves, self.old_curves)
        seg = st.segments
        st.segments = np.concatenate([seg[: self.index], new, seg[self.index + len(old):]]).astype(SEGMENT_DTYPE)
        for k in oc:
            st.curves.pop(k, None)
        st.curves.update({k: v.copy() for k, v in nc.items()})


@dataclass
class _Flags:
    stream: str
    old: tuple[str, ...]
    new: tuple[str, ...]

    def apply(self, st: StreamState, forward: bool = True) -> None:
        st.flags = self.new if forward else self.old


@dataclass
class _Trim:
    stream: str
    old: tuple[int, int, np.ndarray, dict[int, np.ndarray]]
    new: tuple[int, int, np.ndarray, dict[int, np.ndarray]]

    def apply(self, st: StreamState, forward: bool = True) -> None:
        offset, n, seg, curves = self.new if forward else self.old
        st.offset, st.n_frames = offset, n
        st.segments = seg.copy()
        st.curves = {k: v.copy() for k, v in curves.items()}


@dataclass
class Edit:
    """One user-level command: a name, its parameters (for the audit log) and its operations."""

    command: str
    stream: str
    params: dict[str, Any]
    ops: list[Any]
    kind: str = "segments"  # what changed: segments, progress, flags, trim

    @property
    def text(self) -> str:
        return f"{self.command.replace('_', ' ')} ({self.stream})"


Listener = Callable[[str, str | None], None]


class EditSession:
    """The curator's working state over one file: edits, history, audit, atomic save."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self._ds = Dataset.open(self.path)
        self.kind = self._ds.kind
        self._states: dict[str, StreamState] = {}
        self._undo: list[Edit] = []
        self._redo: list[Edit] = []
        self._audit: list[dict[str, Any]] = []
        self._dirty: set[str] = set()
        self._listeners: list[Listener] = []

    # --- lifetime ---------------------------------------------------------------------
    @classmethod
    def open(cls, path: str | os.PathLike) -> EditSession:
        return cls(path)

    def close(self) -> None:
        self._ds.close()

    def __enter__(self) -> EditSession:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def dataset(self) -> Dataset:
        return self._ds

    def subscribe(self, listener: Listener) -> None:
        """``listener(what, stream)`` after every change; ``what`` is segments, progress,
        flags, trim, history or saved."""
        self._listeners.append(listener)

    def unsubscribe(self, listener: Listener) -> None:
        if listener in self._listeners:
            self._listeners.remove(listener)

    def _emit(self, what: str, stream: str | None) -> None:
        for fn in list(self._listeners):
            fn(what, stream)

    # --- reading ----------------------------------------------------------------------
    def names(self) -> list[str]:
        return self._ds.names()

    def state(self, name: str) -> StreamState:
        st = self._states.get(name)
        if st is None:
            st = self._load_state(name)
            self._states[name] = st
        return st

    def _load_state(self, name: str) -> StreamState:
        info = self._ds.info(name)
        n = int(info["frames"])
        flags = info.get(STREAM_FLAGS_ATTR) or []
        flags = tuple(str(f) for f in flags) if isinstance(flags, list) else ()
        st = StreamState(name=name, fps=float(info["fps"]), file_frames=n, n_frames=n, flags=flags,
                         attrs={k: v for k, v in info.items() if k != "segments"})
        if self.kind == "gestures":
            st.segments = np.asarray(info["segments"]).astype(SEGMENT_DTYPE)
            if info.get(PROGRESS_EDITED_ATTR):
                progress = self._ds.read_frames(name, "progress")
                for s in st.segments:
                    a, z = int(s["start"]), int(s["stop"])
                    if not _is_linear(progress[a:z]):
                        st.curves[a] = progress[a:z].astype(np.float32)
        return st

    def segments(self, name: str) -> np.ndarray:
        return self.state(name).segments

    def n_frames(self, name: str) -> int:
        return self.state(name).n_frames

    def read(self, name: str, field: str, start: int = 0, stop: int | None = None) -> np.ndarray:
        """Frames [start, stop) of one per-frame dataset, in current (trimmed) coordinates."""
        st = self.state(name)
        stop = st.n_frames if stop is None else min(int(stop), st.n_frames)
        start = max(0, min(int(start), stop))
        data = self._ds.read_frames(name, field, st.offset + start, st.offset + stop)
        if field == "t" and st.offset:
            data = data - self._ds.read_frames(name, "t", st.offset, st.offset + 1)[0]
        return data

    def has_field(self, name: str, field: str) -> bool:
        return field in self._ds.h5[("streams" if self.kind == "gestures" else "clips")][name]

    def segment_at(self, name: str, frame: int) -> int:
        """Index of the segment holding ``frame``, or -1."""
        seg = self.segments(name)
        i = int(np.searchsorted(seg["start"], frame, side="right")) - 1
        return i if i >= 0 and frame < int(seg["stop"][i]) else -1

    def curve(self, name: str, index: int) -> np.ndarray:
        """The progress curve of segment ``index`` (hand-edited or linear)."""
        st = self.state(name)
        s = st.segments[index]
        a, z = int(s["start"]), int(s["stop"])
        c = st.curves.get(a)
        if c is not None and c.shape[0] == z - a:
            return c.copy()
        n = z - a
        return (np.arange(n, dtype=np.float32) / (n - 1)) if n > 1 else np.ones(1, np.float32)

    def labels(self, name: str, start: int, stop: int) -> tuple[np.ndarray, np.ndarray]:
        """Per-frame ``label`` and ``progress`` of frames [start, stop) as the edits define them."""
        st = self.state(name)
        start, stop = max(0, int(start)), min(int(stop), st.n_frames)
        n = max(0, stop - start)
        label = np.zeros(n, np.int8)
        progress = np.zeros(n, np.float32)
        seg = st.segments
        i0 = int(np.searchsorted(seg["stop"], start, side="right"))
        i1 = int(np.searchsorted(seg["start"], stop, side="left"))
        for i in range(i0, i1):
            a, z = int(seg["start"][i]), int(seg["stop"][i])
            lo, hi = max(a, start), min(z, stop)
            label[lo - start:hi - start] = seg["label"][i]
            c = st.curves.get(a)
            if c is not None and c.shape[0] == z - a:
                progress[lo - start:hi - start] = c[lo - a:hi - a]
            else:
                k = np.arange(lo - a, hi - a, dtype=np.float64)
                progress[lo - start:hi - start] = k / (z - a - 1) if z - a > 1 else 1.0
        return label, progress

    def progress_at(self, name: str, frames: np.ndarray) -> np.ndarray:
        """Progress at arbitrary frames (vectorised; hand-edited curves looked up)."""
        st = self.state(name)
        frames = np.asarray(frames, dtype=np.int64)
        seg = st.segments
        out = np.zeros(frames.shape, np.float32)
        if len(seg) == 0 or frames.size == 0:
            return out
        i = np.searchsorted(seg["start"], frames, side="right") - 1
        ok = i >= 0
        ic = np.where(ok, i, 0)
        a, z = seg["start"][ic], seg["stop"][ic]
        ok &= frames < z
        length = (z - a).astype(np.float64)
        lin = np.where(length > 1, (frames - a) / np.maximum(length - 1, 1), 1.0)
        out[ok] = lin[ok]
        if st.curves:
            for k in np.flatnonzero(ok):
                c = st.curves.get(int(a[k]))
                if c is not None and c.shape[0] == int(length[k]):
                    out[k] = c[int(frames[k] - a[k])]
        return out

    # --- history ----------------------------------------------------------------------
    @property
    def can_undo(self) -> bool:
        return bool(self._undo)

    @property
    def can_redo(self) -> bool:
        return bool(self._redo)

    @property
    def history(self) -> list[str]:
        return [e.text for e in self._undo]

    @property
    def dirty(self) -> bool:
        """Edits since the file was opened or saved that are not undone (undoing them all is clean)."""
        return bool(self._undo)

    def _record(self, action: str, edit: Edit) -> None:
        self._audit.append({"time": now_iso(), "user": _user(), "action": action, "command": edit.command,
                            "stream": edit.stream, "params": edit.params})

    def _run(self, edit: Edit, forward: bool) -> None:
        st = self.state(edit.stream)
        for op in edit.ops if forward else reversed(edit.ops):
            op.apply(st, forward)
        self._dirty.add(edit.stream)

    def _announce(self, edit: Edit) -> None:
        self._emit(edit.kind, edit.stream)
        self._emit("history", edit.stream)

    def do(self, edit: Edit) -> Edit:
        self._run(edit, True)
        self._undo.append(edit)
        self._redo.clear()
        self._record("do", edit)
        self._announce(edit)
        return edit

    def undo(self) -> Edit | None:
        if not self._undo:
            return None
        edit = self._undo.pop()
        self._run(edit, False)
        self._redo.append(edit)
        self._record("undo", edit)
        self._announce(edit)
        return edit

    def redo(self) -> Edit | None:
        if not self._redo:
            return None
        edit = self._redo.pop()
        self._run(edit, True)
        self._undo.append(edit)
        self._record("redo", edit)
        self._announce(edit)
        return edit

    # --- helpers for commands ---------------------------------------------------------
    def _need_segments(self) -> None:
        if self.kind != "gestures":
            raise EditError(f"{self.path}: mocap clips have no segments to edit")

    def _row(self, name: str, index: int) -> np.ndarray:
        self._need_segments()
        seg = self.segments(name)
        if not 0 <= index < len(seg):
            raise EditError(f"{name}: no segment {index} (the stream has {len(seg)})")
        return seg[index: index + 1].copy()

    def _curves_of(self, name: str, rows: np.ndarray) -> dict[int, np.ndarray]:
        st = self.state(name)
        return {int(r["start"]): st.curves[int(r["start"])].copy() for r in rows if int(r["start"]) in st.curves}

    def _check_free(self, name: str, start: int, stop: int, ignore: tuple[int, ...] = ()) -> None:
        st = self.state(name)
        if not 0 <= start < stop <= st.n_frames:
            raise EditError(f"{name}: segment [{start}, {stop}) is empty or outside the {st.n_frames} frames")
        seg = st.segments
        hit = (seg["start"] < stop) & (seg["stop"] > start)
        hit[list(ignore)] = False
        if np.any(hit):
            i = int(np.flatnonzero(hit)[0])
            raise EditError(f"{name}: [{start}, {stop}) would overlap segment {i} "
                            f"[{int(seg['start'][i])}, {int(seg['stop'][i])})")

    def _splice(self, command: str, name: str, index: int, old: np.ndarray, new: np.ndarray,
                params: dict[str, Any], new_curves: dict[int, np.ndarray] | None = None,
                kind: str = "segments") -> Edit:
        op = _Splice(name, index, old, new.astype(SEGMENT_DTYPE), self._curves_of(name, old), new_curves or {})
        if len(old) + len(new) <= 8:  # the audit keeps the rows of small edits
            params = {**params, "before": rows_to_list(old), "after": rows_to_list(new)}
        return self.do(Edit(command, name, params, [op], kind))

    # --- commands on segments ---------------------------------------------------------
    def move_boundary(self, name: str, index: int, side: str, frame: int) -> Edit:
        """Move the ``start`` or ``stop`` (exclusive) of a segment to ``frame``."""
        old = self._row(name, index)
        new = old.copy()
        if side not in ("start", "stop"):
            raise EditError(f"side must be 'start' or 'stop', not {side!r}")
        new[side] = int(frame)
        self._check_free(name, int(new["start"][0]), int(new["stop"][0]), ignore=(index,))
        return self._splice("move_boundary", name, index, old, new,
                            {"index": index, "side": side, "frame": int(frame)})

    def _rows_edit(self, command: str, name: str, index: int | list[int], change: Callable[[np.ndarray], None],
                   params: dict[str, Any], kind: str = "segments") -> Edit:
        """One edit that changes segment ``index`` (or each of a list of them) in place:
        ``change(rows)`` edits a copy of the rows; progress curves are kept."""
        indices = sorted({int(i) for i in np.atleast_1d(index)})
        if not indices:
            raise EditError(f"{name}: select a segment first")
        ops, before, after = [], [], []
        for i in indices:
            old = self._row(name, i)
            new = old.copy()
            change(new)
            curves = self._curves_of(name, old)
            ops.append(_Splice(name, i, old, new.astype(SEGMENT_DTYPE), curves, curves))
            before += rows_to_list(old)
            after += rows_to_list(new)
        where = {"index": indices[0]} if len(indices) == 1 else {"indices": indices}
        if len(indices) <= 8:  # the audit keeps the rows of small edits
            params = {**params, "before": before, "after": after}
        return self.do(Edit(command, name, {**where, **params}, ops, kind))

    def set_class(self, name: str, index: int | list[int], label: int | str) -> Edit:
        """Change the class of a segment (or of several, in one edit); ``prompted`` is kept."""
        cls = _class(label)

        def change(rows: np.ndarray) -> None:
            rows["label"] = cls

        return self._rows_edit("set_class", name, index, change, {"label": CLASSES[cls]})

    def set_prompted(self, name: str, index: int | list[int], label: int | str) -> Edit:
        """Change the class a segment was prompted with (0 or "none": not prompted), of one or several."""
        cls = 0 if label in (0, "none") else _class(label)

        def change(rows: np.ndarray) -> None:
            rows["prompted"] = cls

        return self._rows_edit("set_prompted", name, index, change, {"prompted": CLASSES[cls]})

    def set_segment_flag(self, name: str, index: int | list[int], flag: int | str, on: bool = True) -> Edit:
        """Set or clear one ``SegmentFlag`` (a bit or its name, e.g. "WRONG_DIRECTION") of one or several segments."""
        try:
            bit = int(SegmentFlag[flag.upper()]) if isinstance(flag, str) else int(SegmentFlag(int(flag)))
        except (KeyError, ValueError):
            raise EditError(f"not a segment flag: {flag!r}; flags are {', '.join(f.name for f in SegmentFlag)}") from None

        def change(rows: np.ndarray) -> None:
            rows["flags"] = (rows["flags"] | bit) if on else (rows["flags"] & ~np.uint32(bit))

        command = "mark_segment_bad" if bit == SegmentFlag.BAD else "set_segment_flag"
        params = {"bad": bool(on)} if bit == SegmentFlag.BAD else {"flag": SegmentFlag(bit).name, "on": bool(on)}
        return self._rows_edit(command, name, index, change, params, kind="flags")

    def split(self, name: str, index: int, frame: int) -> Edit:
        """Split a segment at ``frame``: [start, frame) and [frame, stop)."""
        old = self._row(name, index)
        a, z = int(old["start"][0]), int(old["stop"][0])
        if not a < frame < z:
            raise EditError(f"{name}: cannot split segment {index} [{a}, {z}) at frame {frame}")
        new = np.concatenate([old, old])
        new["stop"][0] = frame
        new["start"][1] = frame
        return self._splice("split", name, index, old, new, {"index": index, "frame": int(frame)})

    def merge(self, name: str, index: int) -> Edit:
        """Merge segment ``index`` with the next one (the gap between them joins it)."""
        self._row(name, index)
        seg = self.segments(name)
        if index + 1 >= len(seg):
            raise EditError(f"{name}: segment {index} has no next segment to merge with")
        old = seg[index: index + 2].copy()
        new = old[:1].copy()
        new["stop"] = old["stop"][1]
        new["flags"] = old["flags"][0] | old["flags"][1]
        return self._splice("merge", name, index, old, new, {"index": index})

    def delete(self, name: str, index: int | list[int]) -> Edit:
        """Delete a segment (or several, in one edit); their frames become "none"."""
        indices = sorted({int(i) for i in np.atleast_1d(index)}, reverse=True)  # from the end: indices hold
        if not indices:
            raise EditError(f"{name}: select a segment first")
        rows = [self._row(name, i) for i in indices]
        ops = [_Splice(name, i, old, old[:0], self._curves_of(name, old), {}) for i, old in zip(indices, rows, strict=True)]
        params: dict[str, Any] = {"index": indices[0]} if len(indices) == 1 else {"indices": indices[::-1]}
        if len(indices) <= 8:
            params["before"] = [r for old in rows[::-1] for r in rows_to_list(old)]
            params["after"] = []
        return self.do(Edit("delete", name, params, ops))

    def add_segment(self, name: str, start: int, stop: int, label: int | str) -> Edit:
        self._need_segments()
        start, stop = sorted((int(start), int(stop)))
        cls = _class(label)
        self._check_free(name, start, stop)
        index = int(np.searchsorted(self.segments(name)["start"], start))
        new = np.zeros(1, SEGMENT_DTYPE)
        new[0] = (start, stop, cls, 0, 0)
        return self._splice("add_segment", name, index, new[:0], new,
                            {"index": index, "start": start, "stop": stop, "label": CLASSES[cls]})

    def mark_segment_bad(self, name: str, index: int | list[int], bad: bool = True) -> Edit:
        """Set or clear the ``BAD`` bit of a segment (or of several, in one edit)."""
        return self.set_segment_flag(name, index, SegmentFlag.BAD, bad)

    # --- progress ---------------------------------------------------------------------
    def set_progress(self, name: str, index: int, curve: np.ndarray) -> Edit:
        """Replace a segment's progress by a hand-edited curve (kept monotonic from 0 to 1)."""
        old = self._row(name, index)
        n = int(old["stop"][0] - old["start"][0])
        curve = np.asarray(curve, dtype=np.float64).reshape(-1)
        if curve.shape[0] != n:
            raise EditError(f"{name}: segment {index} has {n} frames, the curve {curve.shape[0]}")
        if not np.all(np.isfinite(curve)):
            raise EditError(f"{name}: a progress curve must be finite")
        c = monotonic_curve(curve)
        new_curves = {} if _is_linear(c) else {int(old["start"][0]): c}
        return self._splice("set_progress", name, index, old, old.copy(),
                            {"index": index, "curve": [round(float(v), 5) for v in c]},
                            new_curves=new_curves, kind="progress")

    def edit_progress(self, name: str, frame: int | np.ndarray, value: float | np.ndarray) -> Edit:
        """Set progress at a frame (or along a stroke of frames and values) in one segment.

        The stroke is interpolated over the frames it spans, made non-decreasing, and the
        frames around it give way (lowered before, raised after), so the curve stays monotonic.
        The segment is the one holding the stroke's first frame; frames outside it are ignored.
        """
        frames = np.atleast_1d(np.asarray(frame, dtype=np.int64))
        values = np.clip(np.atleast_1d(np.asarray(value, dtype=np.float64)), 0.0, 1.0)
        if frames.shape != values.shape or frames.size == 0:
            raise EditError(f"{name}: a progress stroke needs as many values as frames")
        index = self.segment_at(name, int(frames[0]))
        if index < 0:
            raise EditError(f"{name}: frame {int(frames[0])} is outside every segment (progress is 0 there)")
        a = int(self.segments(name)["start"][index])
        c = self.curve(name, index).astype(np.float64)
        k = np.clip(frames - a, 0, c.shape[0] - 1)
        order = np.argsort(k, kind="stable")
        k, values = k[order], values[order]
        k0, k1 = int(k[0]), int(k[-1])
        span = np.arange(k0, k1 + 1)
        c[k0:k1 + 1] = np.maximum.accumulate(np.interp(span, k, values))
        c[:k0] = np.minimum(c[:k0], c[k0])
        c[k1 + 1:] = np.maximum(c[k1 + 1:], c[k1])
        return self.set_progress(name, index, c)

    def derive_progress(self, name: str, index: int | None = None) -> Edit:
        """Re-derive progress from the boundaries (linear) for one segment or the whole stream."""
        self._need_segments()
        st = self.state(name)
        if index is None:
            rows = st.segments.copy()
            return self._splice("derive_progress", name, 0, rows, rows.copy(), {"index": None}, kind="progress")
        old = self._row(name, index)
        return self._splice("derive_progress", name, index, old, old.copy(), {"index": index}, kind="progress")

    # --- commands on streams ----------------------------------------------------------
    def mark_stream_bad(self, name: str, bad: bool = True) -> Edit:
        st = self.state(name)
        new = tuple(f for f in st.flags if f != BAD) + ((BAD,) if bad else ())
        return self.do(Edit("mark_stream_bad", name, {"bad": bool(bad)}, [_Flags(name, st.flags, new)], "flags"))

    def trim(self, name: str, start: int, stop: int) -> Edit:
        """Keep frames [start, stop) of the stream; segments are cut to fit (or dropped)."""
        st = self.state(name)
        start, stop = int(start), int(stop)
        if not 0 <= start < stop <= st.n_frames:
            raise EditError(f"{name}: cannot trim to [{start}, {stop}) of {st.n_frames} frames")
        seg = st.segments.copy()
        keep = (seg["stop"] > start) & (seg["start"] < stop)
        new_seg = seg[keep].copy()
        new_curves: dict[int, np.ndarray] = {}
        for r in new_seg:
            a, z = int(r["start"]), int(r["stop"])
            c = st.curves.get(a)
            if c is not None and a >= start and z <= stop:
                new_curves[a - start] = c.copy()
        new_seg["start"] = np.clip(new_seg["start"], start, stop) - start
        new_seg["stop"] = np.clip(new_seg["stop"], start, stop) - start
        old_state = (st.offset, st.n_frames, st.segments.copy(), {k: v.copy() for k, v in st.curves.items()})
        new_state = (st.offset + start, stop - start, new_seg, new_curves)
        params = {"start": start, "stop": stop, "file_start": st.offset + start, "file_stop": st.offset + stop}
        return self.do(Edit("trim", name, params, [_Trim(name, old_state, new_state)], "trim"))

    # --- saving -----------------------------------------------------------------------
    def save(self, progress: Callable[[str, int], None] | None = None) -> None:
        """Write every change atomically; the history starts afresh on the saved file.

        ``progress(stream, frames_written)`` is called as chunks are written.
        """
        if not self._dirty and not self._audit:
            return
        with Dataset.edit(self.path) as ds:
            root = ds.h5["streams" if self.kind == "gestures" else "clips"]
            for name in sorted(self._dirty):
                st = self.state(name)
                g = root[name]
                if st.offset != 0 or st.n_frames != st.file_frames:
                    _trim_group(g, st.offset, st.n_frames, self.kind, progress)
                if self.kind == "gestures":
                    self._write_labels(g, st, progress)
                g.attrs[STREAM_FLAGS_ATTR] = json.dumps(list(st.flags))
            entries = self._audit + [{"time": now_iso(), "user": _user(), "action": "save", "command": "save",
                                      "stream": None, "params": {"streams": sorted(self._dirty)}}]
            append_audit(ds.h5, entries)
        self._ds.close()
        self._ds = Dataset.open(self.path)
        self._states.clear()
        self._undo.clear()
        self._redo.clear()
        self._audit.clear()
        self._dirty.clear()
        self._emit("saved", None)
        self._emit("history", None)

    def save_as(self, path: str | os.PathLike) -> None:
        """Write the file with every change to ``path`` (atomically), and go on editing there.

        The original is left as it was. ``path`` must not be the open file (that is :meth:`save`).
        """
        path = Path(path)
        if path.exists() and os.path.samefile(path, self.path):
            self.save()
            return
        temp = temp_path_for(path)
        shutil.copyfile(self.path, temp)
        try:
            commit(temp, path)
        finally:
            temp.unlink(missing_ok=True)
        self._ds.close()
        self._audit.append({"time": now_iso(), "user": _user(), "action": "save as", "command": "save_as",
                            "stream": None, "params": {"from": str(self.path)}})
        self.path = path
        self._ds = Dataset.open(path)
        self.save()

    def _write_labels(self, g: h5py.Group, st: StreamState, progress: Callable[[str, int], None] | None) -> None:
        if "segments" in g:
            del g["segments"]
        g.create_dataset("segments", data=st.segments.astype(SEGMENT_DTYPE), maxshape=(None,), chunks=True)
        n = st.n_frames
        edited = False
        for a in range(0, n, WRITE_CHUNK):
            z = min(n, a + WRITE_CHUNK)
            label, prog = self.labels(st.name, a, z)
            g["label"][a:z] = label
            g["progress"][a:z] = prog
            if progress is not None:
                progress(st.name, z)
        for r in st.segments:
            c = st.curves.get(int(r["start"]))
            if c is not None and c.shape[0] == int(r["stop"] - r["start"]) and not _is_linear(c):
                edited = True
                break
        if edited:
            g.attrs[PROGRESS_EDITED_ATTR] = True
        elif PROGRESS_EDITED_ATTR in g.attrs:
            del g.attrs[PROGRESS_EDITED_ATTR]


def _trim_group(g: h5py.Group, offset: int, n: int, kind: str, progress: Callable[[str, int], None] | None) -> None:
    """Rewrite the per-frame datasets of ``g`` to keep frames [offset, offset + n)."""
    fields = _GESTURE_FRAME_FIELDS if kind == "gestures" else _CLIP_FRAME_FIELDS
    t0 = float(g["t"][offset])
    for name in fields:
        if name not in g:
            continue
        old = g[name]
        tmp = f"{name}.trim"
        new = g.create_dataset(tmp, shape=(n,) + old.shape[1:], dtype=old.dtype,
                               chunks=old.chunks or True, maxshape=(None,) + old.shape[1:],
                               compression=old.compression, compression_opts=old.compression_opts,
                               shuffle=old.shuffle)
        for a in range(0, n, WRITE_CHUNK):
            z = min(n, a + WRITE_CHUNK)
            block = old[offset + a: offset + z]
            if name == "t":
                block = block - t0
            new[a:z] = block
            if progress is not None:
                progress(g.name, z)
        del g[name]
        g.move(tmp, name)
    if "video_t" in g:  # the webcam's frame times follow the stream's clock
        vt = g["video_t"][()] - t0
        del g["video_t"]
        g.create_dataset("video_t", data=vt)
    if "take_recognition" in g:  # the recogniser's judgements follow the frames they name
        rows = g["take_recognition"][()]
        rows = rows[(rows["stop"] > offset) & (rows["start"] < offset + n)]
        for key in ("start", "stop"):
            rows[key] = np.clip(rows[key] - offset, 0, n)
        rows["begin"] = np.where(rows["begin"] >= 0, rows["begin"] - offset, -1)
        del g["take_recognition"]
        g.create_dataset("take_recognition", data=rows)
    started = g.attrs.get("started")
    if isinstance(started, bytes):
        started = started.decode()
    if isinstance(started, str) and started:
        try:
            g.attrs["started"] = (_dt.datetime.fromisoformat(started) + _dt.timedelta(seconds=t0)).isoformat()
        except ValueError:
            pass


def append_audit(h5: h5py.File, entries: list[dict[str, Any]]) -> None:
    """Append JSON lines to ``/audit`` (created on first use)."""
    if not entries:
        return
    lines = [json.dumps(e, sort_keys=True) for e in entries]
    dt = h5py.string_dtype("utf-8")
    if AUDIT not in h5:
        h5.create_dataset(AUDIT, shape=(0,), maxshape=(None,), dtype=dt, chunks=(256,))
    ds = h5[AUDIT]
    n = ds.shape[0]
    ds.resize((n + len(lines),))
    ds[n:] = np.array(lines, dtype=object)


def read_audit(ds_or_h5: Dataset | h5py.File) -> list[dict[str, Any]]:
    """The audit log of a file (oldest first)."""
    h5 = ds_or_h5.h5 if isinstance(ds_or_h5, Dataset) else ds_or_h5
    if AUDIT not in h5:
        return []
    return [json.loads(x.decode() if isinstance(x, bytes) else x) for x in h5[AUDIT][()]]
