"""The HDF5 store: ``Dataset`` opens, creates, lists, reads, writes, deletes and splits.

Every write goes to a temporary sibling first and replaces the file in one atomic step when
the ``Dataset`` is closed without an error (see ``touche.data.atomic``), so a crash leaves the
previous version intact. Opening validates the header, the layout (no links out of the file,
sizes the file can back: ``touche.data.h5checks``) and the shape and attributes of every group
without reading the per-frame arrays (``touche.data.validation``); :meth:`Dataset.check` also
reads the values, in chunks. A file this process did not write is first read in an isolated
child process (``touche.data.probe``), so that damage which makes libhdf5 hang or crash
costs one error line. Every read turns libhdf5's errors into one :class:`DatasetError` line.
"""

from __future__ import annotations

import datetime as _dt
import functools
import json
import os
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from touche import __version__
from touche.data import atomic, probe, recording_lock
from touche.data.attrs import decode_attr as _decode_attr
from touche.data.attrs import encode_attr as _encode_attr
from touche.data.attrs import read_attrs as _attrs
from touche.data.gestures import GestureStream
from touche.data.h5checks import (
    LEFT_OVER_SLACK_BYTES,
    SLACK_BYTES,
    DatasetError,
    hdf5_errors,
    layout_problem,
    no_plugins,
)
from touche.data.mocap import MocapClip
from touche.data.names import printable
from touche.data.schema import CLASSES, FORMAT, KINDS, SCHEMA_VERSION, SEGMENT_DTYPE, STREAM_FRAME_FIELDS
from touche.data.validation import (
    CLIP_ATTRS,
    STREAM_ATTRS,
    read_names,
    read_skeleton,
    root_problem,
    structure_problem,
    values_problem,
)
from touche.skeleton import Skeleton

__all__ = ["Dataset", "DatasetError", "assign_fractions", "default_writer", "now_iso", "refuse_layout", "write_root_attrs"]

CHUNK_ROWS = 4096
STR_DTYPE = h5py.string_dtype("utf-8")


def now_iso() -> str:
    return _dt.datetime.now(_dt.UTC).astimezone().isoformat(timespec="seconds")


def default_writer(tool: str = "touche") -> str:
    return f"{tool} (touche-studio {__version__})"


def _frame_ds(group: h5py.Group, name: str, data: np.ndarray, compress: bool = True) -> None:
    chunks = (min(CHUNK_ROWS, max(1, data.shape[0])),) + data.shape[1:]
    group.create_dataset(
        name,
        data=data,
        chunks=chunks,
        maxshape=(None,) + data.shape[1:],
        compression="gzip" if compress else None,
        compression_opts=1 if compress else None,
        shuffle=compress,
    )


def _reading(method):
    """Run a reading method with libhdf5's errors turned into one DatasetError line."""

    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        with hdf5_errors(self.path):
            return method(self, *args, **kwargs)

    return wrapper


# --- the Dataset ----------------------------------------------------------------------------
class Dataset:
    """A gestures or mocap file of schema v1.

    Open with :meth:`open` (read-only), :meth:`create` (new file) or :meth:`edit` (changes to an
    existing file, committed atomically on a clean exit). Use it as a context manager.
    """

    def __init__(self, h5: h5py.File, path: Path, temp: Path | None = None) -> None:
        self._h5 = h5
        self.path = path
        self._temp = temp  # when set, writes go here and are committed on close
        self._kind: str | None = None  # read once: no tool changes a file's kind

    # --- opening -------------------------------------------------------------------------
    @classmethod
    def open(cls, path: str | os.PathLike, *, kind: str | None = None) -> Dataset:
        path = Path(path)
        h5 = _open_h5(path, "r")
        ds = cls(h5, path)
        try:
            ds._validate_structure(kind)
        except BaseException:
            h5.close()
            raise
        return ds

    @classmethod
    def create(
        cls,
        path: str | os.PathLike,
        kind: str,
        *,
        writer: str | None = None,
        overwrite: bool = False,
        attrs: dict[str, Any] | None = None,
    ) -> Dataset:
        path = Path(path)
        if kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, not {kind!r}")
        if path.exists() and not overwrite:
            raise DatasetError(path, "already exists (pass overwrite to replace it)")
        path.parent.mkdir(parents=True, exist_ok=True)
        temp = atomic.temp_path_for(path)
        h5 = h5py.File(temp, "w", track_order=True)
        write_root_attrs(h5, kind, writer=writer, attrs=attrs)
        if kind == "gestures":
            h5.create_group("streams", track_order=True)
        else:
            h5.create_group("clips", track_order=True)
        return cls(h5, path, temp)

    @classmethod
    @contextmanager
    def edit(cls, path: str | os.PathLike) -> Iterator[Dataset]:
        """Edit an existing file: the change lands atomically when the block exits cleanly."""
        path = Path(path)
        Dataset.open(path).close()  # validate before copying
        temp = atomic.copy_for_edit(path)
        try:
            h5 = h5py.File(temp, "r+")
        except BaseException:
            temp.unlink(missing_ok=True)
            raise
        ds = cls(h5, path, temp)
        try:
            yield ds
        except BaseException:
            ds.discard()
            raise
        ds.close()

    def close(self) -> None:
        if not self._h5.id.valid:
            return
        if self._temp is not None:
            self._h5.attrs["modified"] = now_iso()
            self._h5.flush()
            self._h5.close()
            atomic.commit(self._temp, self.path)
            self._temp = None
            probe.trust(self.path)  # written here: no isolated first read needed
        else:
            self._h5.close()

    def discard(self) -> None:
        """Drop uncommitted changes (the file on disk stays as it was)."""
        if self._h5.id.valid:
            self._h5.close()
        if self._temp is not None:
            self._temp.unlink(missing_ok=True)
            self._temp = None

    def __enter__(self) -> Dataset:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None and self._temp is not None:
            self.discard()
        else:
            self.close()

    # --- header --------------------------------------------------------------------------
    @property
    def h5(self) -> h5py.File:
        """The open h5py file, for tool-specific groups documented in SCHEMA.md."""
        return self._h5

    @property
    def writable(self) -> bool:
        return self._temp is not None

    @property
    @_reading
    def kind(self) -> str:
        if self._kind is None:
            self._kind = str(_decode_attr(self._h5.attrs["kind"]))
        return self._kind

    @property
    @_reading
    def attrs(self) -> dict[str, Any]:
        return _attrs(self._h5)

    @property
    @_reading
    def classes(self) -> list[str]:
        return list(_decode_attr(self._h5.attrs.get("classes", json.dumps(CLASSES))))

    def _group_root(self) -> h5py.Group:
        return self._h5["streams" if self.kind == "gestures" else "clips"]

    @_reading
    def _validate_structure(self, expected_kind: str | None) -> None:
        if probe.validated(self.path)[0]:  # the isolated first read validated these very bytes
            problem = root_problem(self._h5, expected_kind)
        else:
            refuse_layout(self._h5, self.path)
            problem = structure_problem(self._h5, expected_kind)
        if problem:
            raise DatasetError(self.path, problem)

    @_reading
    def check(self) -> None:
        """Read every value (in chunks) and raise :class:`DatasetError` at the first problem."""
        validated, problem = probe.validated(self.path)
        if validated:  # the isolated first read checked this very file
            if problem:
                raise DatasetError(self.path, problem)
            return
        root = self._group_root()
        for name in self.names():
            problem = values_problem(root[name], self.kind)
            if problem:
                raise DatasetError(self.path, printable(problem))

    # --- listing -------------------------------------------------------------------------
    @_reading
    def names(self) -> list[str]:
        return list(self._group_root().keys())

    @_reading
    def __contains__(self, name: str) -> bool:
        return name in self._group_root()

    @_reading
    def __len__(self) -> int:
        return len(self._group_root())

    @_reading
    def n_frames(self, name: str) -> int:
        return int(self._group(name)["t"].shape[0])

    @_reading
    def info(self, name: str) -> dict[str, Any]:
        """Attributes, frame count and segment table of a stream/clip, reading no frames."""
        g = self._group(name)
        out = _attrs(g)
        out["frames"] = int(g["t"].shape[0])
        if self.kind == "gestures":
            out["segments"] = g["segments"][()]
        return out

    def _group(self, name: str) -> h5py.Group:
        root = self._group_root()
        if name not in root:
            what = "stream" if self.kind == "gestures" else "clip"
            raise DatasetError(self.path, f"has no {what} {printable(name)!r}")
        return root[name]

    @_reading
    def read_frames(self, name: str, field: str, start: int = 0, stop: int | None = None) -> np.ndarray:
        """A slice of one per-frame dataset, without reading the rest."""
        return self._group(name)[field][start:stop]

    # --- gestures ------------------------------------------------------------------------
    @_reading
    def read_stream(self, name: str) -> GestureStream:
        """The whole stream ``name``, validated (values included) like :meth:`check`."""
        self._require("gestures")
        g = self._group(name)
        a = _attrs(g)
        known = set(STREAM_ATTRS) | {"augmented_from", "augment"}
        try:
            stream = GestureStream(
                name=name,
                t=g["t"][()],
                head=g["head"][()],
                left=g["left"][()],
                right=g["right"][()],
                tracked=g["tracked"][()],
                button=g["button"][()],
                label=g["label"][()],
                progress=g["progress"][()],
                segments=g["segments"][()].astype(SEGMENT_DTYPE),
                fps=a["fps"],
                subject=str(a["subject"]),
                source=str(a["source"]),
                started=str(a["started"]),
                height_m=float(a["height_m"]),
                handedness=str(a["handedness"]),
                augmented_from=(str(a["augmented_from"]) or None) if "augmented_from" in a else None,
                augment=a.get("augment") or None,
                frame_flags=g["frame_flags"][()] if "frame_flags" in g else None,
                attrs={k: v for k, v in a.items() if k not in known},
            )
        except ValueError as e:
            raise DatasetError(self.path, printable(e)) from None
        return self._valid(stream, "stream")

    def _valid(self, item: GestureStream | MocapClip, what: str) -> GestureStream | MocapClip:
        """``item`` read from this file, or the first schema-v1 problem of its values."""
        problems = item.problems()
        if problems:
            raise DatasetError(self.path, f"{what} {printable(item.name)!r}: {printable(problems[0])}")
        return item

    def streams(self) -> Iterator[GestureStream]:
        for name in self.names():
            yield self.read_stream(name)

    def write_stream(self, stream: GestureStream, *, overwrite: bool = False) -> None:
        self._require("gestures", write=True)
        problems = stream.problems()
        if problems:
            raise DatasetError(self.path, f"stream {stream.name!r}: {problems[0]}")
        root = self._h5["streams"]
        if stream.name in root:
            if not overwrite:
                raise DatasetError(self.path, f"already has a stream {stream.name!r}")
            del root[stream.name]
        g = root.create_group(stream.name, track_order=True)
        for key in STREAM_FRAME_FIELDS:
            _frame_ds(g, key, getattr(stream, key))
        if stream.frame_flags is not None:
            _frame_ds(g, "frame_flags", stream.frame_flags)
        g.create_dataset("segments", data=stream.segments, maxshape=(None,), chunks=True)
        attrs = {
            "fps": stream.fps,
            "subject": stream.subject,
            "source": stream.source,
            "started": stream.started or now_iso(),
            "height_m": stream.height_m,
            "handedness": stream.handedness,
        }
        if stream.augmented_from:
            attrs["augmented_from"] = stream.augmented_from
            attrs["augment"] = stream.augment or {}
        attrs.update(stream.attrs)
        for k, v in attrs.items():
            g.attrs[k] = _encode_attr(v)

    # --- mocap ---------------------------------------------------------------------------
    @property
    @_reading
    def skeleton(self) -> Skeleton:
        self._require("mocap")
        if "skeleton" not in self._h5:
            raise DatasetError(self.path, "has no /skeleton group")
        return read_skeleton(self._h5["skeleton"])

    def write_skeleton(self, skeleton: Skeleton) -> None:
        self._require("mocap", write=True)
        if "skeleton" in self._h5:
            del self._h5["skeleton"]
        sk = self._h5.create_group("skeleton")
        sk.create_dataset("joints", data=np.array(skeleton.joints, dtype=object), dtype=STR_DTYPE)
        sk.create_dataset("parents", data=np.array(skeleton.parents, dtype=np.int32))
        sk.create_dataset("offsets", data=skeleton.offsets.astype(np.float32))

    @_reading
    def read_clip(self, name: str) -> MocapClip:
        """The whole clip ``name``, validated (values included) like :meth:`check`."""
        self._require("mocap")
        g = self._group(name)
        a = _attrs(g)
        try:
            clip = MocapClip(
                name=name,
                t=g["t"][()],
                joint_pos=g["joint_pos"][()],
                joint_rot=g["joint_rot"][()],
                sword=g["sword"][()],
                opponent_sword=g["opponent_sword"][()],
                fps=a["fps"],
                kind=str(a["kind"]),
                direction=int(a["direction"]),
                source=str(a["source"]),
                cleaning=a["cleaning"] if isinstance(a["cleaning"], dict) else {},
                attrs={k: v for k, v in a.items() if k not in CLIP_ATTRS},
            )
        except ValueError as e:
            raise DatasetError(self.path, printable(e)) from None
        return self._valid(clip, "clip")

    def clips(self) -> Iterator[MocapClip]:
        for name in self.names():
            yield self.read_clip(name)

    def write_clip(self, clip: MocapClip, *, overwrite: bool = False) -> None:
        self._require("mocap", write=True)
        if "skeleton" not in self._h5:
            raise DatasetError(self.path, "write the skeleton before the clips")
        n_joints = self._h5["skeleton"]["joints"].shape[0]
        if clip.n_joints != n_joints:
            raise DatasetError(self.path, f"clip {clip.name!r} has {clip.n_joints} joints, the skeleton {n_joints}")
        problems = clip.problems()
        if problems:
            raise DatasetError(self.path, f"clip {clip.name!r}: {problems[0]}")
        root = self._h5["clips"]
        if clip.name in root:
            if not overwrite:
                raise DatasetError(self.path, f"already has a clip {clip.name!r}")
            del root[clip.name]
        g = root.create_group(clip.name, track_order=True)
        for key in ("t", "joint_pos", "joint_rot", "sword", "opponent_sword"):
            _frame_ds(g, key, getattr(clip, key))
        attrs = {
            "fps": clip.fps,
            "kind": clip.kind,
            "direction": clip.direction,
            "source": clip.source,
            "cleaning": clip.cleaning,
        }
        attrs.update(clip.attrs)
        for k, v in attrs.items():
            g.attrs[k] = _encode_attr(v)

    # --- deleting and splitting ----------------------------------------------------------
    def delete(self, name: str) -> None:
        self._require(None, write=True)
        del self._group_root()[self._group(name).name.rsplit("/", 1)[-1]]
        for split, members in self.splits().items():
            if name in members:
                self.set_split(split, [m for m in members if m != name])

    @_reading
    def splits(self) -> dict[str, list[str]]:
        if "splits" not in self._h5:
            return {}
        return {k: read_names(v) for k, v in self._h5["splits"].items()}

    def set_split(self, split: str, names: Iterable[str]) -> None:
        self._require(None, write=True)
        names = list(names)
        missing = [n for n in names if n not in self]
        if missing:
            raise DatasetError(self.path, f"split {split!r} names {missing[0]!r}, which is not in the file")
        grp = self._h5.require_group("splits")
        if split in grp:
            del grp[split]
        grp.create_dataset(split, data=np.array(names, dtype=object), dtype=STR_DTYPE)

    def make_splits(
        self,
        fractions: dict[str, float] | None = None,
        *,
        seed: int = 0,
    ) -> dict[str, list[str]]:
        """Split by stream/clip, keeping every augmented copy with its original.

        Default fractions: gestures train 0.70 / val 0.15 / test 0.15 (the paper's 70 % for
        training), mocap train 0.8 / test 0.2.
        """
        result = self.propose_splits(fractions, seed=seed)
        for split, names in result.items():
            self.set_split(split, names)
        return result

    @_reading
    def propose_splits(
        self,
        fractions: dict[str, float] | None = None,
        *,
        seed: int = 0,
    ) -> dict[str, list[str]]:
        """The splits :meth:`make_splits` would write, without writing them (read-only files)."""
        if fractions is None:
            fractions = {"train": 0.7, "val": 0.15, "test": 0.15} if self.kind == "gestures" else {"train": 0.8, "test": 0.2}
        groups: dict[str, list[str]] = {}
        root = self._group_root()
        for name in self.names():
            origin = _decode_attr(root[name].attrs.get("augmented_from", "")) or name
            groups.setdefault(str(origin), []).append(name)
        keys = sorted(groups)
        order = np.random.default_rng(seed).permutation(len(keys))
        keys = [keys[i] for i in order]
        out = assign_fractions(keys, fractions)
        return {split: sorted(n for k in ks for n in groups[k]) for split, ks in out.items()}

    # --- summary -------------------------------------------------------------------------
    @_reading
    def summary(self) -> dict[str, Any]:
        f = self._h5
        out: dict[str, Any] = {
            "path": str(self.path),
            "format": FORMAT,
            "schema": int(np.asarray(f.attrs["schema"])),
            "kind": self.kind,
            "created": str(_decode_attr(f.attrs["created"])),
            "writer": str(_decode_attr(f.attrs["writer"])),
        }
        root = self._group_root()
        items = []
        total_frames = 0
        total_seconds = 0.0
        if self.kind == "gestures":
            counts = np.zeros(len(CLASSES), dtype=np.int64)
            for name in self.names():
                g = root[name]
                a = _attrs(g)
                n = int(g["t"].shape[0])
                seg = g["segments"][()]
                c = np.bincount(seg["label"].astype(int), minlength=len(CLASSES))[: len(CLASSES)]
                counts += c
                total_frames += n
                total_seconds += n / float(a["fps"])
                item = {
                    "name": name,
                    "frames": n,
                    "seconds": round(n / float(a["fps"]), 3),
                    "fps": float(a["fps"]),
                    "subject": a["subject"],
                    "source": a["source"],
                    "height_m": float(a["height_m"]),
                    "handedness": a["handedness"],
                    "segments": len(seg),
                    "flagged_segments": int(np.count_nonzero(seg["flags"])),
                    "class_counts": {CLASSES[i]: int(c[i]) for i in range(1, len(CLASSES))},
                }
                if a.get("augmented_from"):
                    item["augmented_from"] = a["augmented_from"]
                    item["augment"] = a.get("augment", {})
                items.append(item)
            out["streams"] = items
            out["class_counts"] = {CLASSES[i]: int(counts[i]) for i in range(1, len(CLASSES))}
        else:
            kinds: dict[str, int] = {}
            if "skeleton" in f:
                out["skeleton"] = {"joints": int(f["skeleton"]["joints"].shape[0])}
            for name in self.names():
                g = root[name]
                a = _attrs(g)
                n = int(g["t"].shape[0])
                total_frames += n
                total_seconds += n / float(a["fps"])
                kinds[a["kind"]] = kinds.get(a["kind"], 0) + 1
                item = {
                    "name": name,
                    "frames": n,
                    "seconds": round(n / float(a["fps"]), 3),
                    "fps": float(a["fps"]),
                    "kind": a["kind"],
                    "direction": CLASSES[int(a["direction"])],
                    "source": a["source"],
                }
                if isinstance(a.get("cleaning"), dict) and a["cleaning"]:
                    item["cleaning"] = _cleaning_digest(a["cleaning"])
                items.append(item)
            out["clips"] = items
            out["clip_kinds"] = kinds
        out["frames"] = total_frames
        out["seconds"] = round(total_seconds, 3)
        out["splits"] = {k: len(v) for k, v in self.splits().items()}
        augmented = [i for i in items if i.get("augmented_from")]
        out["provenance"] = {
            "originals": len(items) - len(augmented),
            "augmented": len(augmented),
        }
        return out

    def _require(self, kind: str | None, write: bool = False) -> None:
        if kind is not None and self.kind != kind:
            raise DatasetError(self.path, f"is a {self.kind} file; this needs a {kind} file")
        if write and not self.writable:
            raise DatasetError(self.path, "is open read-only (use Dataset.edit or Dataset.create)")


def _cleaning_digest(report: dict[str, Any]) -> dict[str, Any]:
    """The top-level numbers of a cleaning report (its ``summary`` when it has one)."""
    summary = report.get("summary", report)
    return {k: v for k, v in summary.items() if isinstance(v, (int, float, str))}


def assign_fractions(keys: list[str], fractions: dict[str, float]) -> dict[str, list[str]]:
    """Deal ``keys`` (already shuffled) to splits by fraction; each split gets one if it can."""
    splits = list(fractions)
    total = sum(fractions.values())
    n = len(keys)
    exact = [n * fractions[s] / total for s in splits]
    counts = [int(np.floor(x)) for x in exact]
    # largest remainder; ties go to the earlier split (train first)
    for i in sorted(range(len(splits)), key=lambda i: (-(exact[i] - counts[i]), i))[: n - sum(counts)]:
        counts[i] += 1
    if n >= len(splits):
        for i in range(len(splits)):
            if counts[i] == 0:
                j = int(np.argmax(counts))
                counts[j] -= 1
                counts[i] = 1
    out, i = {}, 0
    for s, c in zip(splits, counts):
        out[s] = keys[i : i + c]
        i += c
    return out


def write_root_attrs(h5: h5py.File, kind: str, *, writer: str | None = None, attrs: dict[str, Any] | None = None) -> None:
    h5.attrs["format"] = FORMAT
    h5.attrs["schema"] = np.int64(SCHEMA_VERSION)
    h5.attrs["kind"] = kind
    h5.attrs["created"] = now_iso()
    h5.attrs["writer"] = writer or default_writer()
    if kind == "gestures":
        h5.attrs["classes"] = json.dumps(list(CLASSES))
    for k, v in (attrs or {}).items():
        h5.attrs[k] = _encode_attr(v)


def _open_h5(path: Path, mode: str) -> h5py.File:
    if not path.exists():
        raise DatasetError(path, "no such file")
    if path.is_dir():
        raise DatasetError(path, "is a folder, not a dataset file")
    if not h5py.is_hdf5(path):
        size = path.stat().st_size
        raise DatasetError(path, f"is not an HDF5 file ({size} bytes, no HDF5 signature)")
    writer = recording_lock.holder(path)
    if writer is not None:
        raise DatasetError(path, f"is being recorded right now (writer process {writer}); open it when the recording ends")
    probe.ensure_readable(path)
    no_plugins()
    try:
        return h5py.File(path, mode)
    except OSError as e:
        msg = str(e)
        if "already open for write" in msg or "file locking" in msg.lower():
            raise DatasetError(path, "was left open by a writer that did not finish; run `touche recover` on it") from None
        raise DatasetError(path, f"cannot be read as HDF5 (truncated or damaged): {printable(msg.splitlines()[0])}") from None


def refuse_layout(f: h5py.File, path: Path, *, left_over: bool = False) -> None:
    """Raise :class:`DatasetError` when ``f`` holds links, external data or sizes it cannot back
    (``left_over``: a killed recording, whose last rows may be claimed but never written)."""
    with hdf5_errors(path):
        problem = layout_problem(f, path.stat().st_size, LEFT_OVER_SLACK_BYTES if left_over else SLACK_BYTES)
    if problem:
        raise DatasetError(path, problem)
