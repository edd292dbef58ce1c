"""Fight recordings (schema v1, ``kind = "fight"``): a whole fight, to play back or render.

One file holds the player's poses and the character's, frame by frame at 90 Hz, the planner's
state and the recogniser's answer, every event (the same JSON objects as the event log), the
parameters and the models used (``datasets/SCHEMA.md``, "Fight files"). :func:`write_fight`
writes atomically (a temporary sibling, then one rename); :func:`read_fight` checks the header,
every shape and every dataset's size against the bytes really in the file before reading, and
then the values, and rejects a bad file with one line naming it and the problem.

Glossary: N frames, J joints; poses are x y z qx qy qz qw; the character's pose is in character
space and ``placement`` (N, 7) is the character frame in the world (``touche.runtime.placement``).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from touche.data import atomic
from touche.data.gestures import quat_problem
from touche.data.limits import limit
from touche.data.schema import FORMAT, SCHEMA_VERSION
from touche.data.store import DatasetError, default_writer, now_iso
from touche.skeleton import Skeleton

KIND = "fight"
STATES = ("approach", "defend", "attack")  # the values of character/state
STR = h5py.string_dtype("utf-8")
# group/dataset -> (dtype, trailing shape; "J" the skeleton's joints)
LAYOUT: dict[str, tuple[str, tuple]] = {
    "player/t": ("<f8", ()),
    "player/head": ("<f4", (7,)),
    "player/left": ("<f4", (7,)),
    "player/right": ("<f4", (7,)),
    "player/tracked": ("|b1", (3,)),
    "player/button": ("|b1", ()),
    "character/joint_pos": ("<f4", ("J", 3)),
    "character/joint_rot": ("<f4", ("J", 4)),
    "character/sword": ("<f4", (2, 3)),
    "character/placement": ("<f4", (7,)),
    "character/state": ("|i1", ()),
    "recognition/label": ("|i1", ()),
    "recognition/progress": ("<f4", ()),
}
ATTRS = ("fps", "seed", "preset", "params", "config", "models", "source")


@dataclass(frozen=True, eq=False)
class FightRecording:
    """A recorded fight: per-frame arrays (``LAYOUT`` without the group names), events, header."""

    skeleton: Skeleton
    arrays: dict[str, np.ndarray]  # "player/head" -> (N, 7), ...
    events: list[dict[str, Any]]
    fps: float = 90.0
    seed: int = 0
    preset: dict[str, Any] = field(default_factory=dict)
    params: dict[str, Any] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)
    models: dict[str, Any] = field(default_factory=dict)
    source: dict[str, Any] = field(default_factory=dict)
    stats: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = self.n_frames
        j = self.skeleton.n_joints
        for name, (_, tail) in LAYOUT.items():
            a = self.arrays.get(name)
            want = (n,) + tuple(j if d == "J" else d for d in tail)
            if a is None or a.shape != want:
                raise ValueError(f"fight array {name} has shape {None if a is None else a.shape}, expected {want}")

    @property
    def n_frames(self) -> int:
        return int(len(self.arrays["player/t"]))

    @property
    def duration(self) -> float:
        return self.n_frames / self.fps

    def __getitem__(self, name: str) -> np.ndarray:
        return self.arrays[name]


# --- writing --------------------------------------------------------------------------------
def write_fight(path: str | os.PathLike, rec: FightRecording, *, writer: str | None = None) -> Path:
    """Write ``rec`` to ``path`` atomically (replacing a file there)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temp = atomic.temp_path_for(path)
    try:
        with h5py.File(temp, "w", track_order=True) as h5:
            _write(h5, rec, writer)
        atomic.commit(temp, path)
    except BaseException:
        temp.unlink(missing_ok=True)
        raise
    return path


def _write(h5: h5py.File, rec: FightRecording, writer: str | None) -> None:
    a = h5.attrs
    a["format"], a["schema"], a["kind"] = FORMAT, np.int64(SCHEMA_VERSION), KIND
    a["created"], a["writer"] = now_iso(), writer or default_writer("touche play")
    a["fps"], a["seed"] = float(rec.fps), np.int64(rec.seed)
    for key in ("preset", "params", "config", "models", "source", "stats"):
        a[key] = json.dumps(getattr(rec, key))
    a["states"] = json.dumps(list(STATES))
    sk = h5.create_group("skeleton")
    sk.create_dataset("joints", data=np.array(rec.skeleton.joints, dtype=object), dtype=STR)
    sk.create_dataset("parents", data=np.array(rec.skeleton.parents, dtype=np.int32))
    sk.create_dataset("offsets", data=rec.skeleton.offsets.astype(np.float32))
    n = rec.n_frames
    for name, (dtype, _) in LAYOUT.items():
        data = np.ascontiguousarray(rec.arrays[name], dtype=np.dtype(dtype))
        chunks = (min(4096, max(1, n)),) + data.shape[1:]
        h5.create_dataset(name, data=data, chunks=chunks, compression="gzip", compression_opts=1, shuffle=True)
    lines = [json.dumps(e, separators=(",", ":")) for e in rec.events]
    h5.create_dataset("events", data=np.array(lines, dtype=object), dtype=STR)


# --- reading --------------------------------------------------------------------------------
def is_fight(path: str | os.PathLike) -> bool:
    """Whether ``path`` is an HDF5 file whose root says it is a fight (its root attributes only:
    :func:`read_fight` checks the rest)."""
    p = Path(path)
    if not p.is_file() or not h5py.is_hdf5(p):
        return False
    try:
        with h5py.File(p, "r") as h5:
            return _text(h5.attrs.get("kind", "")) == KIND
    except OSError:
        return False


def read_fight(path: str | os.PathLike) -> FightRecording:
    """Read and validate a fight file; :class:`DatasetError` (one line) when it is not usable."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(path, "no such file" if not path.exists() else "is not a file")
    if not h5py.is_hdf5(path):
        raise DatasetError(path, f"is not an HDF5 file ({path.stat().st_size} bytes, no HDF5 signature)")
    try:
        with h5py.File(path, "r") as h5:
            return _read(h5, path)
    except OSError as e:
        raise DatasetError(path, f"cannot be read as HDF5 (truncated or damaged): {str(e).splitlines()[0]}") from None


def _read(h5: h5py.File, path: Path) -> FightRecording:
    header = _header(h5, path)
    skeleton = _skeleton(h5, path)
    n = _check_layout(h5, path, skeleton.n_joints)
    arrays = {name: h5[name][()] for name in LAYOUT}
    problem = _values_problem(arrays)
    if problem:
        raise DatasetError(path, problem)
    events = _events(h5, path)
    try:
        return FightRecording(skeleton, arrays, events, **header)
    except (TypeError, ValueError) as e:  # pragma: no cover - the checks above come first
        raise DatasetError(path, f"{e} (n = {n})") from None


def _header(h5: h5py.File, path: Path) -> dict[str, Any]:
    a = h5.attrs
    if _text(a.get("format")) != FORMAT:
        raise DatasetError(path, f"not a Touché file (root attribute format={_text(a.get('format'))!r})")
    try:
        schema = int(np.asarray(a.get("schema", -1)))
    except (TypeError, ValueError):
        schema = -1
    if schema != SCHEMA_VERSION:
        raise DatasetError(path, f"schema version {schema} is not supported (this reader knows {SCHEMA_VERSION})")
    if _text(a.get("kind")) != KIND:
        raise DatasetError(path, f"is a {_text(a.get('kind'))!r} file, expected a fight file")
    for key in ATTRS:
        if key not in a:
            raise DatasetError(path, f"lacks root attribute {key!r}")
    out: dict[str, Any] = {"fps": float(np.asarray(a["fps"])), "seed": int(np.asarray(a["seed"]))}
    for key in ("preset", "params", "config", "models", "source", "stats"):
        try:
            out[key] = json.loads(_text(a.get(key, "{}")))
        except ValueError:
            raise DatasetError(path, f"root attribute {key!r} is not JSON") from None
    if not 1.0 <= out["fps"] <= 10_000.0:
        raise DatasetError(path, f"has fps {out['fps']}")
    return out


def _skeleton(h5: h5py.File, path: Path) -> Skeleton:
    if "skeleton" not in h5 or not isinstance(h5["skeleton"], h5py.Group):
        raise DatasetError(path, "has no /skeleton group")
    sk = h5["skeleton"]
    try:
        shapes = {k: sk[k].shape for k in ("joints", "parents", "offsets")}
    except KeyError as e:
        raise DatasetError(path, f"/skeleton lacks dataset {e.args[0]}") from None
    j = shapes["joints"][0] if shapes["joints"] else 0
    if not 0 < j <= limit("max_joints") or shapes["parents"] != (j,) or shapes["offsets"] != (j, 3):
        raise DatasetError(path, f"/skeleton datasets disagree: {shapes}")
    joints = [x.decode() if isinstance(x, bytes) else str(x) for x in sk["joints"][()]]
    try:
        return Skeleton(joints, sk["parents"][()].tolist(), sk["offsets"][()])
    except ValueError as e:
        raise DatasetError(path, f"/skeleton: {e}") from None


def _check_layout(h5: h5py.File, path: Path, n_joints: int) -> int:
    """Frames of the file, after checking every per-frame dataset's shape, dtype and size."""
    file_size = path.stat().st_size
    n: int | None = None
    for name, (dtype, tail) in LAYOUT.items():
        ds = h5.get(name)
        if not isinstance(ds, h5py.Dataset):
            raise DatasetError(path, f"has no dataset /{name}")
        want = tuple(n_joints if d == "J" else d for d in tail)
        if ds.ndim != 1 + len(want) or tuple(ds.shape[1:]) != want:
            raise DatasetError(path, f"/{name} has shape {ds.shape}, expected {('N',) + want}".replace("'", ""))
        if ds.shape[0] > limit("max_frames"):
            raise DatasetError(path, f"/{name} claims {ds.shape[0]:,} frames: corrupt or absurd size")
        if ds.dtype.kind != np.dtype(dtype).kind:
            raise DatasetError(path, f"/{name} has dtype {ds.dtype}, expected {np.dtype(dtype)}")
        if n is None:
            n = int(ds.shape[0])
        elif ds.shape[0] != n:
            raise DatasetError(path, f"/{name} has {ds.shape[0]} frames, /player/t {n}")
        problem = _storage_problem(ds, file_size)
        if problem:
            raise DatasetError(path, f"/{name} {problem}: truncated or forged")
    ev = h5.get("events")
    if not isinstance(ev, h5py.Dataset) or ev.ndim != 1 or ev.dtype.kind not in "OSU":
        raise DatasetError(path, "has no /events list of JSON strings")
    if ev.shape[0] > limit("max_frames") or ev.id.get_storage_size() > file_size:
        raise DatasetError(path, f"/events claims {ev.shape[0]:,} events: corrupt or truncated")
    return int(n or 0)


def _storage_problem(ds: h5py.Dataset, file_size: int) -> str | None:
    """Whether ``ds``'s data is really in the file (checked before anything is allocated)."""
    stored = ds.id.get_storage_size()
    if stored > file_size:
        return f"claims {stored:,} bytes of data in a file of {file_size:,}"
    if ds.size == 0:
        return None
    if ds.chunks is None:
        return f"holds {stored:,} of its {ds.nbytes:,} bytes" if stored < ds.nbytes else None
    rows = ds.chunks[0]
    want = -(-ds.shape[0] // rows)  # one chunk per block of rows (the trailing axes fit in one chunk)
    have = ds.id.get_num_chunks()
    return f"has {have:,} of its {want:,} chunks" if have < want else None


def _values_problem(arrays: dict[str, np.ndarray]) -> str | None:
    t = arrays["player/t"]
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        return "/player/t is not strictly increasing"
    for name in ("player/head", "player/left", "player/right", "character/placement"):
        a = arrays[name]
        if not np.all(np.isfinite(a[:, :3])):
            return f"/{name} positions hold NaN or infinite values"
        q = quat_problem(a[:, 3:], f"/{name} rotations")
        if q:
            return q
    for name in ("character/joint_pos", "character/sword", "recognition/progress"):
        if not np.all(np.isfinite(arrays[name])):
            return f"/{name} holds NaN or infinite values"
    q = quat_problem(arrays["character/joint_rot"], "/character/joint_rot")
    if q:
        return q
    s = arrays["character/state"]
    if len(s) and (s.min() < 0 or s.max() >= len(STATES)):
        return f"/character/state holds {int(s.max())}, not a state index 0..{len(STATES) - 1}"
    lab = arrays["recognition/label"]
    if len(lab) and (lab.min() < 0 or lab.max() > 8):
        return "/recognition/label holds values outside the classes 0..8"
    return None


def _events(h5: h5py.File, path: Path) -> list[dict[str, Any]]:
    out = []
    for i, line in enumerate(h5["events"][()]):
        try:
            e = json.loads(_text(line))
        except ValueError:
            raise DatasetError(path, f"/events[{i}] is not JSON") from None
        if not isinstance(e, dict) or "type" not in e or "t" not in e:
            raise DatasetError(path, f"/events[{i}] is not an event object with a type and a time")
        out.append(e)
    return out


def _text(v: Any) -> str:
    if isinstance(v, bytes):
        return v.decode("utf-8", "replace")
    return "" if v is None else str(v)
