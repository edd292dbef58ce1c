"""Crash-safe recording: an SWMR append writer and ``recover`` for files left by a kill.

The writer creates every dataset up front (resizable), switches the file to SWMR mode and
appends blocks of frames, flushing at least every ``flush_interval`` seconds. A writer killed
with ``kill -9`` leaves a file that h5py opens with ``swmr=True`` holding every flushed row;
:func:`recover` turns it into an ordinary schema-v1 file (the damaged original is kept beside
it as ``NAME.unrecovered.h5``).

While recording, ``label`` holds the prompted class during a press and ``progress`` is 0;
``close`` (or ``recover``) re-derives both from the segment table, as schema v1 requires.

The writer holds the file's recording lock (:mod:`touche.data.recording_lock`) from before
it creates the file until it has finalised it, so ``recover`` refuses a file that is still
being written and the recording goes on. ``recover`` never replaces an earlier backup: a
second recovery keeps its original as ``NAME.unrecovered-2.h5``, and so on.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from touche.data import atomic, probe, recording_lock
from touche.data.attrs import decode_attr, encode_attr
from touche.data.gestures import GestureStream, labels_from_segments, segments_from_button
from touche.data.h5checks import hdf5_errors, no_plugins
from touche.data.names import check_name, printable
from touche.data.schema import (
    GESTURE_FPS,
    N_CLASSES,
    SEGMENT_DTYPE,
    STREAM_FRAME_FIELDS,
    SegmentFlag,
)
from touche.data.store import Dataset, DatasetError, default_writer, now_iso, refuse_layout, write_root_attrs

LIVE_CHUNK_ROWS = 512
_FIELDS = dict(STREAM_FRAME_FIELDS, frame_flags=(np.dtype("u1"), ()))


class LiveStreamWriter:
    """Append one gestures stream to a new file, crash-safe.

    ``append`` takes k frames at once (arrays with the frame axis first) and buffers them;
    the buffer goes to disk when ``flush_interval`` seconds have passed since the last flush.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        name: str,
        *,
        fps: float = GESTURE_FPS,
        subject: str = "",
        source: str = "",
        started: str | None = None,
        height_m: float = 1.75,
        handedness: str = "right",
        attrs: dict[str, Any] | None = None,
        flush_interval: float = 1.0,
        writer: str | None = None,
        overwrite: bool = False,
        clock=time.monotonic,
    ) -> None:
        self.path = Path(path)
        self.name = check_name(name, "stream name")
        self.closed = False
        self._lock = self._take_lock(overwrite)
        try:
            self._h5 = h5py.File(self.path, "w-", libver="latest")  # exclusive: never through a link
        except BaseException:
            self._lock.release()
            raise
        self.flush_interval = float(flush_interval)
        self._clock = clock
        write_root_attrs(self._h5, "gestures", writer=writer or default_writer("touche record"))
        self._h5.attrs["recording"] = "in progress"
        g = self._h5.create_group("streams").create_group(name)
        stream_attrs = {
            "fps": float(fps),
            "subject": subject,
            "source": source,
            "started": started or now_iso(),
            "height_m": float(height_m),
            "handedness": handedness,
        }
        stream_attrs.update(attrs or {})
        for k, v in stream_attrs.items():
            g.attrs[k] = encode_attr(v)
        self._ds = {}
        for key, (dtype, tail) in _FIELDS.items():
            self._ds[key] = g.create_dataset(
                key, shape=(0,) + tail, maxshape=(None,) + tail, dtype=dtype, chunks=(LIVE_CHUNK_ROWS,) + tail
            )
        self._seg = g.create_dataset("segments", shape=(0,), maxshape=(None,), dtype=SEGMENT_DTYPE, chunks=(256,))
        self._h5.swmr_mode = True
        self._buffer: dict[str, list[np.ndarray]] = {k: [] for k in _FIELDS}
        self._seg_buffer: list[tuple] = []
        self._n_written = 0
        self._n_buffered = 0
        self._last_flush = self._clock()

    def _take_lock(self, overwrite: bool) -> recording_lock.RecordingLock:
        """The recording lock, taken before the file exists; an old file goes only if allowed."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            lock = recording_lock.RecordingLock(self.path).acquire()
        except BlockingIOError:
            raise DatasetError(self.path, "is being recorded by another writer") from None
        if os.path.lexists(self.path):
            if not overwrite:
                lock.release()
                raise DatasetError(self.path, "already exists: refusing to record over it")
            os.unlink(self.path)  # the link itself, never what it points to
        return lock

    @property
    def n_frames(self) -> int:
        return self._n_written + self._n_buffered

    def append(self, t, head, left, right, tracked, button, label=None, frame_flags=None) -> None:
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        k = t.shape[0]
        cols = {
            "t": t,
            "head": np.asarray(head, dtype=np.float32).reshape(k, 7),
            "left": np.asarray(left, dtype=np.float32).reshape(k, 7),
            "right": np.asarray(right, dtype=np.float32).reshape(k, 7),
            "tracked": np.asarray(tracked, dtype=bool).reshape(k, 3),
            "button": np.asarray(button, dtype=bool).reshape(k),
            "label": np.zeros(k, np.int8) if label is None else np.asarray(label, dtype=np.int8).reshape(k),
            "progress": np.zeros(k, np.float32),
            "frame_flags": np.zeros(k, np.uint8) if frame_flags is None else np.asarray(frame_flags, np.uint8).reshape(k),
        }
        for key, arr in cols.items():
            self._buffer[key].append(arr)
        self._n_buffered += k
        if self._clock() - self._last_flush >= self.flush_interval:
            self.flush()

    def add_segment(self, start: int, stop: int, label: int, prompted: int | None = None, flags: int = 0) -> None:
        self._seg_buffer.append((int(start), int(stop), int(label), int(label if prompted is None else prompted), int(flags)))
        if self._clock() - self._last_flush >= self.flush_interval:
            self.flush()

    def set_segment_flags(self, index: int, flags: int) -> None:
        """Change the flags of segment ``index`` (written or still buffered), e.g. on a redo."""
        written = self._seg.shape[0]
        if index < written:
            row = self._seg[index]
            row["flags"] = int(flags)
            self._seg[index] = row
        else:
            i = index - written
            self._seg_buffer[i] = self._seg_buffer[i][:4] + (int(flags),)

    @property
    def n_segments(self) -> int:
        return int(self._seg.shape[0]) + len(self._seg_buffer)

    def flush(self) -> None:
        if self._n_buffered:
            n0, k = self._n_written, self._n_buffered
            for key, ds in self._ds.items():
                block = np.concatenate(self._buffer[key], axis=0)
                ds.resize(n0 + k, axis=0)
                ds[n0 : n0 + k] = block
                self._buffer[key].clear()
            self._n_written += k
            self._n_buffered = 0
        if self._seg_buffer:
            rows = np.array(self._seg_buffer, dtype=SEGMENT_DTYPE)
            m0 = self._seg.shape[0]
            self._seg.resize(m0 + len(rows), axis=0)
            self._seg[m0:] = rows
            self._seg_buffer.clear()
        self._h5.flush()
        self._last_flush = self._clock()

    def close(self) -> Path:
        """Flush, leave SWMR mode and finalise labels/progress; returns the file path."""
        if self.closed:
            return self.path
        try:
            self.flush()
            self._h5.close()
            self.closed = True
            with h5py.File(self.path, "r+") as f:
                _finalise(f)
            probe.trust(self.path)
        finally:
            self._lock.release()
        return self.path

    def __enter__(self) -> LiveStreamWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _finalise(f: h5py.File) -> None:
    for g in f["streams"].values():
        n = g["t"].shape[0]
        seg = g["segments"][()]
        label, progress = labels_from_segments(n, seg)
        g["label"][...] = label
        g["progress"][...] = progress
    f.attrs["recording"] = "complete"
    f.attrs["modified"] = now_iso()


def open_left_over(path: Path) -> h5py.File:
    """A file left by a writer, opened read-only however its writer left it (SWMR or not)."""
    if not path.exists():
        raise DatasetError(path, "no such file")
    if not h5py.is_hdf5(path):
        raise DatasetError(path, "is not an HDF5 file: nothing to recover")
    no_plugins()
    errors = []
    for kwargs in ({"swmr": True}, {}, {"locking": False}):
        try:
            return h5py.File(path, "r", **kwargs)
        except OSError as e:
            errors.append(printable(str(e).splitlines()[0]))
    raise DatasetError(path, f"cannot be opened even in SWMR mode ({errors[0]})")


def _refuse_live(path: Path) -> recording_lock.RecordingLock:
    """The recording lock of ``path`` for the recovery, or an error while a writer holds it."""
    writer = recording_lock.holder(path)
    if writer is not None:
        raise DatasetError(path, f"is being recorded right now (writer process {writer}): nothing to recover, "
                                 "the recording goes on")
    try:
        return recording_lock.RecordingLock(path).acquire()
    except BlockingIOError:
        raise DatasetError(path, "is being recorded right now: nothing to recover") from None


def recover(path: str | os.PathLike) -> dict[str, Any]:
    """Make a file left by a killed writer readable by plain h5py, keeping every flushed frame.

    Returns a report: ``{"status": "recovered"|"complete", "streams": {name: {"frames": n,
    "segments": m, "open_segment": bool}}, "backup": path}``. Refuses a file whose writer is
    still recording (it holds the recording lock).
    """
    path = Path(path)
    lock = _refuse_live(path)
    try:
        report = _recover(path)
    finally:
        lock.release()
    if report["status"] == "complete":
        Dataset.open(path).close()  # nothing to repair: it must be a valid file
    return report


def _recover(path: Path) -> dict[str, Any]:
    probe.ensure_readable(path, mode="raw")
    with open_left_over(path) as f:
        refuse_layout(f, path, left_over=True)
        with hdf5_errors(path):
            if decode_attr(f.attrs.get("recording", "complete")) == "complete":
                return {"status": "complete", "streams": {}, "backup": None}
            writer, streams, report = _read_left_over(f, path)
    backup = _keep_original(path)
    with Dataset.create(path, "gestures", writer=str(writer), overwrite=True) as out:
        out.h5.attrs["recording"] = "recovered"
        for s in streams:
            out.write_stream(_repair_quaternions(s))
    report["backup"] = str(backup)
    return report


def _keep_original(path: Path) -> Path:
    """A new hard link (or copy) of ``path`` named NAME.unrecovered[-K].h5, never an old one."""
    for k in range(1, 1000):
        backup = path.with_name(path.stem + (".unrecovered" if k == 1 else f".unrecovered-{k}") + path.suffix)
        try:
            os.link(path, backup)  # fails if the name is taken: an earlier backup stays
            return backup
        except FileExistsError:
            continue
        except OSError:  # a filesystem without hard links: copy into a new file instead
            try:
                fd = atomic.create_exclusive(backup)
            except FileExistsError:
                continue
            with open(path, "rb") as src, os.fdopen(fd, "wb") as dst:
                shutil.copyfileobj(src, dst)
            return backup
    raise DatasetError(path, "has 999 backups already (NAME.unrecovered-K.h5): move some away")


def _read_left_over(f: h5py.File, path: Path) -> tuple[str, list[GestureStream], dict[str, Any]]:
    report: dict[str, Any] = {"status": "recovered", "streams": {}}
    streams: list[GestureStream] = []
    if "streams" not in f or not isinstance(f["streams"], h5py.Group):
        raise DatasetError(path, "has no /streams group: not a recording")
    writer = decode_attr(f.attrs.get("writer", default_writer()))
    for name, g in f["streams"].items():
        stream, open_segment = _left_over_stream(path, name, g)
        streams.append(stream)
        report["streams"][name] = {"frames": stream.n_frames, "segments": len(stream.segments), "open_segment": open_segment}
    return str(writer), streams, report


def _left_over_stream(path: Path, name: str, g: h5py.Group) -> tuple[GestureStream, bool]:
    check_name(name, f"{path}: stream name")
    if not isinstance(g, h5py.Group) or any(k not in g for k in ("t", "head", "left", "right", "tracked", "button")):
        raise DatasetError(path, f"/streams/{printable(name)} is not a recording stream")
    lengths = [g[k].shape[0] for k in STREAM_FRAME_FIELDS if k in g]
    n = min(lengths) if lengths else 0
    cols = {k: g[k][:n] for k in _FIELDS if k in g}
    seg = np.asarray(g["segments"][()]).astype(SEGMENT_DTYPE) if "segments" in g else np.zeros(0, SEGMENT_DTYPE)
    seg = seg[seg["stop"] <= n]
    open_segment = False
    if n and "label" in cols and cols["button"][-1]:
        presses = segments_from_button(cols["button"])
        start, stop = presses[-1]
        if not len(seg) or seg["stop"][-1] <= start:
            lab = int(cols["label"][start]) or 0
            if 0 < lab < N_CLASSES:
                row = np.array([(start, stop, lab, lab, int(SegmentFlag.INCOMPLETE))], dtype=SEGMENT_DTYPE)
                seg = np.concatenate([seg, row])
                open_segment = True
    a = {k: decode_attr(v) for k, v in g.attrs.items()}
    label, progress = labels_from_segments(n, seg)
    extra = {k: v for k, v in a.items() if k not in ("fps", "subject", "source", "started", "height_m", "handedness")}
    extra["recovered"] = True
    try:
        stream = GestureStream(
            name=name,
            t=cols["t"],
            head=cols["head"],
            left=cols["left"],
            right=cols["right"],
            tracked=cols["tracked"],
            button=cols["button"],
            label=label,
            progress=progress,
            segments=seg,
            frame_flags=cols.get("frame_flags"),
            fps=float(a.get("fps", GESTURE_FPS)),
            subject=str(a.get("subject", "")),
            source=str(a.get("source", "")),
            started=str(a.get("started", "")),
            height_m=float(a.get("height_m", 1.75)),
            handedness=str(a.get("handedness", "right")),
            attrs=extra,
        )
    except (ValueError, TypeError) as e:
        raise DatasetError(path, f"stream {printable(name)!r}: {printable(e)}") from None
    return stream, open_segment


def _repair_quaternions(s: GestureStream) -> GestureStream:
    """Rows never written hold zeros: replace an all-zero pose by the previous one."""
    fixed = {}
    for key in ("head", "left", "right"):
        arr = s.__getattribute__(key).copy()
        bad = np.linalg.norm(arr[:, 3:], axis=1) < 0.5
        if np.any(bad):
            idx = np.where(~bad, np.arange(len(arr)), 0)
            np.maximum.accumulate(idx, out=idx)
            arr = arr[idx]
            arr[np.linalg.norm(arr[:, 3:], axis=1) < 0.5] = (0, 0, 0, 0, 0, 0, 1)
        fixed[key] = arr
    return s.replace(**fixed) if fixed else s
