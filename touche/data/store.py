"""The HDF5 store: ``Dataset`` opens, creates, lists, reads, writes, deletes and splits.

Every write goes to a temporary sibling first and replaces the file in one atomic step when
the ``Dataset`` is closed without an error (see ``touche.data.atomic``), so a crash leaves the
previous version intact. Opening validates the header and the shape of every group without
reading the per-frame arrays; :meth:`Dataset.check` also reads the values, in chunks.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from touche import ToucheError, __version__
from touche.data import atomic
from touche.data.gestures import (
    PROGRESS_EDITED_ATTR,
    GestureStream,
    check_segments,
    labels_from_segments,
    progress_problem,
    quat_problem,
)
from touche.data.mocap import MocapClip
from touche.data.schema import (
    CLASSES,
    CLIP_KINDS,
    FORMAT,
    KINDS,
    MAX_FRAMES,
    MAX_JOINTS,
    SCHEMA_VERSION,
    SEGMENT_DTYPE,
    STREAM_FRAME_FIELDS,
    STREAM_OPTIONAL_FRAME_FIELDS,
)
from touche.skeleton import Skeleton

CHUNK_ROWS = 4096
CHECK_CHUNK_ROWS = 1 << 20
STR_DTYPE = h5py.string_dtype("utf-8")

_STREAM_ATTRS = ("fps", "subject", "source", "started", "height_m", "handedness")
_CLIP_ATTRS = ("fps", "kind", "direction", "source", "cleaning")


class DatasetError(ToucheError):
    """A dataset file that cannot be used, with the file and the problem named."""

    def __init__(self, path: str | os.PathLike, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


def now_iso() -> str:
    return _dt.datetime.now(_dt.UTC).astimezone().isoformat(timespec="seconds")


def default_writer(tool: str = "touche") -> str:
    return f"{tool} (touche-studio {__version__})"


# --- attribute coding -----------------------------------------------------------------------
def _encode_attr(value: Any) -> Any:
    if isinstance(value, (dict, list, tuple)):
        return json.dumps(value)
    if value is None:
        return ""
    return value


def _decode_attr(value: Any) -> Any:
    if isinstance(value, bytes):
        value = value.decode("utf-8")
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, str) and value[:1] in "{[":
        try:
            return json.loads(value)
        except ValueError:
            return value
    return value


def _attrs(obj: h5py.HLObject) -> dict[str, Any]:
    return {k: _decode_attr(v) for k, v in obj.attrs.items()}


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


# --- validation ----------------------------------------------------------------------------
def _check_frame_dataset(
    group: h5py.Group, name: str, expected_tail: tuple[int, ...], kind: str
) -> tuple[int | None, str | None]:
    """Return (frames, problem) for one per-frame dataset, reading no data."""
    if name not in group:
        return None, f"{group.name} has no dataset {name!r}"
    ds = group[name]
    if not isinstance(ds, h5py.Dataset):
        return None, f"{group.name}/{name} is not a dataset"
    shape = ds.shape
    if shape is None or len(shape) != 1 + len(expected_tail) or tuple(shape[1:]) != expected_tail:
        tail = ", ".join(str(d) for d in expected_tail)
        want = f"(N, {tail})" if tail else "(N,)"
        return None, f"{group.name}/{name} has shape {shape}, expected {want}"
    if shape[0] > MAX_FRAMES:
        return None, f"{group.name}/{name} claims {shape[0]:,} frames (more than {MAX_FRAMES:,}): corrupt or absurd size"
    if ds.dtype.kind != kind and not (kind == "f" and ds.dtype.kind in "iu") and not (kind == "b" and ds.dtype.kind in "iu"):
        return None, f"{group.name}/{name} has dtype {ds.dtype}, expected {'float' if kind == 'f' else kind}"
    return int(shape[0]), None


def _dtype_kind(dtype: np.dtype) -> str:
    return dtype.kind


def _check_stream_group(g: h5py.Group) -> str | None:
    frames: dict[str, int] = {}
    fields = dict(STREAM_FRAME_FIELDS)
    fields.update({k: v for k, v in STREAM_OPTIONAL_FRAME_FIELDS.items() if k in g})
    for name, (dtype, tail) in fields.items():
        n, problem = _check_frame_dataset(g, name, tail, _dtype_kind(dtype))
        if problem:
            return problem
        frames[name] = n
    if len(set(frames.values())) > 1:
        detail = ", ".join(f"{k} {v}" for k, v in frames.items())
        return f"{g.name} has datasets of mismatched lengths ({detail})"
    if "segments" not in g:
        return f"{g.name} has no dataset 'segments'"
    seg = g["segments"]
    if not isinstance(seg, h5py.Dataset) or seg.dtype.names is None or not set(SEGMENT_DTYPE.names) <= set(seg.dtype.names):
        return f"{g.name}/segments must be a table of {', '.join(SEGMENT_DTYPE.names)}"
    if seg.ndim != 1 or seg.shape[0] > MAX_FRAMES:
        return f"{g.name}/segments has shape {seg.shape}"
    for key in _STREAM_ATTRS:
        if key not in g.attrs:
            return f"{g.name} lacks attribute {key!r}"
    fps = float(np.asarray(g.attrs["fps"]))
    if not (0 < fps < 10_000):
        return f"{g.name} has fps {fps}"
    return None


def _check_clip_group(g: h5py.Group, n_joints: int | None) -> str | None:
    frames: dict[str, int] = {}
    n, problem = _check_frame_dataset(g, "t", (), "f")
    if problem:
        return problem
    frames["t"] = n
    for name, tail in (("joint_pos", 3), ("joint_rot", 4)):
        if name not in g or not isinstance(g[name], h5py.Dataset):
            return f"{g.name} has no dataset {name!r}"
        shape = g[name].shape
        if len(shape) != 3 or shape[2] != tail:
            return f"{g.name}/{name} has shape {shape}, expected (N, J, {tail})"
        if shape[0] > MAX_FRAMES or shape[1] > MAX_JOINTS:
            return f"{g.name}/{name} claims shape {shape}: corrupt or absurd size"
        if n_joints is not None and shape[1] != n_joints:
            return f"{g.name}/{name} has {shape[1]} joints but the skeleton has {n_joints}"
        frames[name] = shape[0]
    for name in ("sword", "opponent_sword"):
        n, problem = _check_frame_dataset(g, name, (2, 3), "f")
        if problem:
            return problem
        frames[name] = n
    if len(set(frames.values())) > 1:
        detail = ", ".join(f"{k} {v}" for k, v in frames.items())
        return f"{g.name} has datasets of mismatched lengths ({detail})"
    for key in _CLIP_ATTRS:
        if key not in g.attrs:
            return f"{g.name} lacks attribute {key!r}"
    kind = _decode_attr(g.attrs["kind"])
    if kind not in CLIP_KINDS:
        return f"{g.name} has kind {kind!r}, expected one of {', '.join(CLIP_KINDS)}"
    return None


def _check_values(g: h5py.Group, kind: str) -> str | None:
    """Read the values of a stream or clip in chunks and report the first problem."""
    if kind == "gestures":
        n = g["t"].shape[0]
        for start in range(0, n, CHECK_CHUNK_ROWS):
            stop = min(n, start + CHECK_CHUNK_ROWS)
            for dev in ("head", "left", "right"):
                block = g[dev][start:stop]
                if not np.all(np.isfinite(block[:, :3])):
                    return f"{g.name}/{dev} positions hold NaN or infinite values"
                q = quat_problem(block[:, 3:], f"{g.name}/{dev} rotations")
                if q:
                    return q
            t = g["t"][max(0, start - 1):stop]
            if np.any(~np.isfinite(t)) or np.any(np.diff(t) <= 0):
                return f"{g.name}/t is not strictly increasing"
        seg = g["segments"][()]
        problem = check_segments(seg, n)
        if problem:
            return f"{g.name}: {problem}"
        if n <= 4 * CHECK_CHUNK_ROWS:
            label, _ = labels_from_segments(n, seg)
            if not np.array_equal(label, g["label"][()]):
                return f"{g.name}/label does not follow the segment table"
            edited = bool(_decode_attr(g.attrs.get(PROGRESS_EDITED_ATTR, False)))
            problem = progress_problem(g["progress"][()], seg, edited)
            if problem:
                return f"{g.name}/{problem}"
    else:
        n = g["t"].shape[0]
        step = max(1, CHECK_CHUNK_ROWS // max(1, g["joint_pos"].shape[1]))
        for start in range(0, n, step):
            stop = min(n, start + step)
            for name in ("joint_pos", "sword", "opponent_sword"):
                if not np.all(np.isfinite(g[name][start:stop])):
                    return f"{g.name}/{name} holds NaN or infinite values"
            q = quat_problem(g["joint_rot"][start:stop], f"{g.name}/joint_rot")
            if q:
                return q
    return None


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
    def kind(self) -> str:
        return str(_decode_attr(self._h5.attrs["kind"]))

    @property
    def attrs(self) -> dict[str, Any]:
        return _attrs(self._h5)

    @property
    def classes(self) -> list[str]:
        return list(_decode_attr(self._h5.attrs.get("classes", json.dumps(CLASSES))))

    def _group_root(self) -> h5py.Group:
        return self._h5["streams" if self.kind == "gestures" else "clips"]

    def _validate_structure(self, expected_kind: str | None) -> None:
        f, path = self._h5, self.path
        fmt = _decode_attr(f.attrs.get("format", ""))
        if fmt != FORMAT:
            raise DatasetError(path, f"not a Touché dataset (root attribute format={fmt!r}, expected {FORMAT!r})")
        try:
            schema = int(np.asarray(f.attrs.get("schema", -1)))
        except (TypeError, ValueError):
            schema = -1
        if schema != SCHEMA_VERSION:
            raise DatasetError(path, f"schema version {schema} is not supported (this reader knows {SCHEMA_VERSION})")
        kind = _decode_attr(f.attrs.get("kind", ""))
        if kind not in KINDS:
            raise DatasetError(path, f"kind {kind!r} is neither 'gestures' nor 'mocap'")
        if expected_kind is not None and kind != expected_kind:
            raise DatasetError(path, f"is a {kind} file, expected a {expected_kind} file")
        for key in ("created", "writer"):
            if key not in f.attrs:
                raise DatasetError(path, f"lacks root attribute {key!r}")
        if kind == "gestures":
            classes = _decode_attr(f.attrs.get("classes", ""))
            if not isinstance(classes, list) or classes != list(CLASSES):
                raise DatasetError(path, f"root attribute classes must be the JSON list {json.dumps(list(CLASSES))}")
            if "streams" not in f:
                raise DatasetError(path, "has no /streams group")
            for name, g in f["streams"].items():
                problem = _check_stream_group(g) if isinstance(g, h5py.Group) else f"/streams/{name} is not a group"
                if problem:
                    raise DatasetError(path, problem)
        else:
            n_joints = None
            if "skeleton" in f:
                sk = f["skeleton"]
                try:
                    shapes = {k: sk[k].shape for k in ("joints", "parents", "offsets")}
                except KeyError as e:
                    raise DatasetError(path, f"/skeleton lacks dataset {e.args[0]}") from None
                n_joints = shapes["joints"][0] if shapes["joints"] else 0
                if shapes["parents"] != (n_joints,) or shapes["offsets"] != (n_joints, 3) or n_joints > MAX_JOINTS:
                    raise DatasetError(path, f"/skeleton datasets disagree: {shapes}")
            if "clips" not in f:
                raise DatasetError(path, "has no /clips group")
            if len(f["clips"]) and "skeleton" not in f:
                raise DatasetError(path, "has clips but no /skeleton group")
            for name, g in f["clips"].items():
                problem = _check_clip_group(g, n_joints) if isinstance(g, h5py.Group) else f"/clips/{name} is not a group"
                if problem:
                    raise DatasetError(path, problem)
        if "splits" in f:
            names = set(self.names())
            for split, ds in f["splits"].items():
                missing = [n for n in _read_names(ds) if n not in names]
                if missing:
                    raise DatasetError(path, f"split {split!r} names {missing[0]!r}, which is not in the file")

    def check(self) -> None:
        """Read every value (in chunks) and raise :class:`DatasetError` at the first problem."""
        root = self._group_root()
        for name in self.names():
            problem = _check_values(root[name], self.kind)
            if problem:
                raise DatasetError(self.path, problem)
        if self.kind == "mocap" and "skeleton" in self._h5:
            try:
                _ = self.skeleton
            except ValueError as e:
                raise DatasetError(self.path, f"/skeleton: {e}") from None

    # --- listing -------------------------------------------------------------------------
    def names(self) -> list[str]:
        return list(self._group_root().keys())

    def __contains__(self, name: str) -> bool:
        return name in self._group_root()

    def __len__(self) -> int:
        return len(self._group_root())

    def n_frames(self, name: str) -> int:
        return int(self._group_root()[name]["t"].shape[0])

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
            raise DatasetError(self.path, f"has no {what} {name!r}")
        return root[name]

    def read_frames(self, name: str, field: str, start: int = 0, stop: int | None = None) -> np.ndarray:
        """A slice of one per-frame dataset, without reading the rest."""
        return self._group(name)[field][start:stop]

    # --- gestures ------------------------------------------------------------------------
    def read_stream(self, name: str) -> GestureStream:
        self._require("gestures")
        g = self._group(name)
        a = _attrs(g)
        known = set(_STREAM_ATTRS) | {"augmented_from", "augment"}
        try:
            return GestureStream(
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
            raise DatasetError(self.path, str(e)) from None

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
    def skeleton(self) -> Skeleton:
        self._require("mocap")
        if "skeleton" not in self._h5:
            raise DatasetError(self.path, "has no /skeleton group")
        sk = self._h5["skeleton"]
        joints = [j.decode() if isinstance(j, bytes) else str(j) for j in sk["joints"][()]]
        return Skeleton(joints, sk["parents"][()].tolist(), sk["offsets"][()])

    def write_skeleton(self, skeleton: Skeleton) -> None:
        self._require("mocap", write=True)
        if "skeleton" in self._h5:
            del self._h5["skeleton"]
        sk = self._h5.create_group("skeleton")
        sk.create_dataset("joints", data=np.array(skeleton.joints, dtype=object), dtype=STR_DTYPE)
        sk.create_dataset("parents", data=np.array(skeleton.parents, dtype=np.int32))
        sk.create_dataset("offsets", data=skeleton.offsets.astype(np.float32))

    def read_clip(self, name: str) -> MocapClip:
        self._require("mocap")
        g = self._group(name)
        a = _attrs(g)
        try:
            return MocapClip(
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
                attrs={k: v for k, v in a.items() if k not in _CLIP_ATTRS},
            )
        except ValueError as e:
            raise DatasetError(self.path, str(e)) from None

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

    def splits(self) -> dict[str, list[str]]:
        if "splits" not in self._h5:
            return {}
        return {k: _read_names(v) for k, v in self._h5["splits"].items()}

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


def _read_names(ds: h5py.Dataset) -> list[str]:
    return [n.decode() if isinstance(n, bytes) else str(n) for n in ds[()]]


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
    try:
        return h5py.File(path, mode)
    except OSError as e:
        msg = str(e)
        if "already open for write" in msg or "file locking" in msg.lower():
            raise DatasetError(path, "was left open by a writer that did not finish; run `touche recover` on it") from None
        raise DatasetError(path, f"cannot be read as HDF5 (truncated or damaged): {msg.splitlines()[0]}") from None
