"""Validation of schema-v1 files: the header, groups and attributes at open, values in chunks.

``structure_problem`` reads no per-frame data: it checks the root attributes, the names, the
shape and type of every dataset and the value of every stream and clip attribute (a rate of
1e-300 Hz or a handedness of "both" is refused here, not discovered by a trainer).
``values_problem`` reads one stream or clip in chunks of ``CHECK_CHUNK_ROWS`` rows.
"""

from __future__ import annotations

import json

import h5py
import numpy as np

from touche.data.attrs import decode_attr, is_number
from touche.data.gestures import (
    PROGRESS_EDITED_ATTR,
    check_segments,
    height_problem,
    labels_in_range,
    progress_problem,
    quat_problem,
    rate_problem,
)
from touche.data.limits import hint, limit
from touche.data.names import name_problem, printable
from touche.data.schema import (
    CLASSES,
    CLIP_KINDS,
    FORMAT,
    HANDEDNESS,
    KINDS,
    N_CLASSES,
    SCHEMA_VERSION,
    SEGMENT_DTYPE,
    STREAM_FRAME_FIELDS,
    STREAM_OPTIONAL_FRAME_FIELDS,
)
from touche.skeleton import Skeleton

CHECK_CHUNK_ROWS = 1 << 20
STREAM_ATTRS = ("fps", "subject", "source", "started", "height_m", "handedness")
CLIP_ATTRS = ("fps", "kind", "direction", "source", "cleaning")


# --- the root --------------------------------------------------------------------------------
def root_problem(f: h5py.File, expected_kind: str | None) -> str | None:
    fmt = decode_attr(f.attrs.get("format", ""))
    if fmt != FORMAT:
        return f"not a Touché dataset (root attribute format={printable(fmt)!r}, expected {FORMAT!r})"
    schema = decode_attr(f.attrs.get("schema", None))
    if not (isinstance(schema, int) and not isinstance(schema, bool)) or schema != SCHEMA_VERSION:
        shown = printable(schema if isinstance(schema, (int, float, str)) else type(schema).__name__)
        return f"schema version {shown} is not supported (this reader knows the integer {SCHEMA_VERSION})"
    kind = decode_attr(f.attrs.get("kind", ""))
    if kind not in KINDS:
        return f"kind {printable(kind)!r} is neither 'gestures' nor 'mocap'"
    if expected_kind is not None and kind != expected_kind:
        return f"is a {kind} file, expected a {expected_kind} file"
    for key in ("created", "writer"):
        if key not in f.attrs:
            return f"lacks root attribute {key!r}"
        if not isinstance(decode_attr(f.attrs[key]), str):
            return f"root attribute {key!r} is not text"
    if kind == "gestures":
        classes = decode_attr(f.attrs.get("classes", ""))
        if not isinstance(classes, list) or classes != list(CLASSES):
            return f"root attribute classes must be the JSON list {json.dumps(list(CLASSES))}"
    return None


def member_name_problem(group: h5py.Group, what: str) -> str | None:
    for name in group:
        problem = name_problem(name)
        if problem:
            return f"{what} name '{printable(name)}' {problem}"
    return None


# --- per-frame datasets -----------------------------------------------------------------------
_ACCEPTED_KINDS = {"f": "fiu", "b": "biu", "i": "iu", "u": "u"}  # what each expected kind accepts


def _kind_ok(actual: str, expected: str) -> bool:
    return actual in _ACCEPTED_KINDS.get(expected, expected)


def frame_dataset_problem(group: h5py.Group, name: str, tail: tuple[int, ...], kind: str) -> tuple[int | None, str | None]:
    """(frames, problem) of one per-frame dataset, reading no data."""
    if name not in group:
        return None, f"{group.name} has no dataset {name!r}"
    ds = group[name]
    if not isinstance(ds, h5py.Dataset):
        return None, f"{group.name}/{name} is not a dataset"
    shape = ds.shape
    if shape is None or len(shape) != 1 + len(tail) or tuple(shape[1:]) != tail:
        want = f"(N, {', '.join(str(d) for d in tail)})" if tail else "(N,)"
        return None, f"{group.name}/{name} has shape {shape}, expected {want}"
    max_frames = limit("max_frames")
    if shape[0] > max_frames:
        return None, f"{group.name}/{name} claims {shape[0]:,} frames: corrupt or absurd size ({hint('max_frames')})"
    if ds.dtype.names is not None or ds.dtype.subdtype is not None or not _kind_ok(ds.dtype.kind, kind):
        return None, f"{group.name}/{name} has dtype {ds.dtype}, expected {'float' if kind == 'f' else kind}"
    return int(shape[0]), None


def _lengths_problem(g: h5py.Group, frames: dict[str, int]) -> str | None:
    if len(set(frames.values())) > 1:
        detail = ", ".join(f"{k} {v}" for k, v in frames.items())
        return f"{g.name} has datasets of mismatched lengths ({detail})"
    return None


# --- attributes of streams and clips ------------------------------------------------------------
def _number_problem(g: h5py.Group, key: str, check) -> str | None:
    """A numeric attribute that ``check`` (a ``*_problem`` of touche.data.gestures) accepts."""
    value = decode_attr(g.attrs[key])
    if not is_number(value):
        return f"{g.name} attribute {key!r} is not a number"
    problem = check(float(value))
    return f"{g.name}: {problem}" if problem else None


def _text_problem(g: h5py.Group, keys: tuple[str, ...]) -> str | None:
    for key in keys:
        if key in g.attrs and not isinstance(decode_attr(g.attrs[key]), str):
            return f"{g.name} attribute {key!r} is not text"
    return None


def _flags_problem(g: h5py.Group) -> str | None:
    if "flags" not in g.attrs:
        return None
    flags = decode_attr(g.attrs["flags"])
    if flags == "" or (isinstance(flags, list) and all(isinstance(x, str) for x in flags)):
        return None
    return f"{g.name} attribute 'flags' is not a JSON list of strings"


def stream_attrs_problem(g: h5py.Group) -> str | None:
    for key in STREAM_ATTRS:
        if key not in g.attrs:
            return f"{g.name} lacks attribute {key!r}"
    problem = _number_problem(g, "fps", rate_problem) or _number_problem(g, "height_m", height_problem)
    if problem:
        return problem
    hand = decode_attr(g.attrs["handedness"])
    if hand not in HANDEDNESS:
        return f"{g.name} has handedness {printable(hand)!r}, expected one of {', '.join(HANDEDNESS)}"
    problem = _text_problem(g, ("subject", "source", "started", "augmented_from", "video")) or _flags_problem(g)
    if problem:
        return problem
    if PROGRESS_EDITED_ATTR in g.attrs and not isinstance(decode_attr(g.attrs[PROGRESS_EDITED_ATTR]), (bool, int)):
        return f"{g.name} attribute {PROGRESS_EDITED_ATTR!r} is not a boolean"
    if "video" in g.attrs and decode_attr(g.attrs["video"]) and (problem := name_problem(decode_attr(g.attrs["video"]))):
        return f"{g.name} attribute 'video' {problem}: it must name a file beside the dataset"
    return None


def clip_attrs_problem(g: h5py.Group) -> str | None:
    for key in CLIP_ATTRS:
        if key not in g.attrs:
            return f"{g.name} lacks attribute {key!r}"
    problem = _number_problem(g, "fps", rate_problem)
    if problem:
        return problem
    kind = decode_attr(g.attrs["kind"])
    if kind not in CLIP_KINDS:
        return f"{g.name} has kind {printable(kind)!r}, expected one of {', '.join(CLIP_KINDS)}"
    direction = decode_attr(g.attrs["direction"])
    if not (isinstance(direction, int) and not isinstance(direction, bool)) or not 0 <= direction < N_CLASSES:
        return f"{g.name} has direction {printable(repr(direction))}, expected a class index 0..{N_CLASSES - 1}"
    cleaning = decode_attr(g.attrs["cleaning"])
    if not isinstance(cleaning, dict) and cleaning != "":
        return f"{g.name} attribute 'cleaning' is not a JSON object"
    return _text_problem(g, ("source",)) or _flags_problem(g)


# --- groups -------------------------------------------------------------------------------------
def stream_group_problem(g: h5py.Group) -> str | None:
    frames: dict[str, int] = {}
    fields = dict(STREAM_FRAME_FIELDS)
    fields.update({k: v for k, v in STREAM_OPTIONAL_FRAME_FIELDS.items() if k in g})
    for name, (dtype, tail) in fields.items():
        n, problem = frame_dataset_problem(g, name, tail, dtype.kind)
        if problem:
            return problem
        frames[name] = n
    problem = _lengths_problem(g, frames)
    if problem:
        return problem
    if "segments" not in g:
        return f"{g.name} has no dataset 'segments'"
    seg = g["segments"]
    if not isinstance(seg, h5py.Dataset) or seg.dtype.names is None or not set(SEGMENT_DTYPE.names) <= set(seg.dtype.names):
        return f"{g.name}/segments must be a table of {', '.join(SEGMENT_DTYPE.names)}"
    if any(seg.dtype[k].kind not in "iu" for k in SEGMENT_DTYPE.names):
        return f"{g.name}/segments must hold integers"
    if seg.ndim != 1 or seg.shape[0] > frames["t"]:
        return f"{g.name}/segments has shape {seg.shape} for {frames['t']} frames"
    problem = stream_attrs_problem(g)
    if problem:
        return problem
    table = np.asarray(seg[()]).astype(SEGMENT_DTYPE)
    problem = check_segments(table, frames["t"])
    return f"{g.name}: {problem}" if problem else None


def clip_group_problem(g: h5py.Group, n_joints: int | None) -> str | None:
    frames: dict[str, int] = {}
    n, problem = frame_dataset_problem(g, "t", (), "f")
    if problem:
        return problem
    frames["t"] = n
    joints = n_joints if n_joints is not None else (g["joint_pos"].shape[1] if _is_3d(g, "joint_pos") else 0)
    for name, tail in (("joint_pos", (joints, 3)), ("joint_rot", (joints, 4)), ("sword", (2, 3)), ("opponent_sword", (2, 3))):
        n, problem = frame_dataset_problem(g, name, tail, "f")
        if problem:
            if n_joints is not None and name.startswith("joint") and _is_3d(g, name):
                return f"{g.name}/{name} has {g[name].shape[1]} joints but the skeleton has {n_joints}"
            return problem
        frames[name] = n
    return _lengths_problem(g, frames) or clip_attrs_problem(g)


def _is_3d(g: h5py.Group, name: str) -> bool:
    return name in g and isinstance(g[name], h5py.Dataset) and g[name].ndim == 3


def skeleton_problem(f: h5py.File) -> tuple[int | None, str | None]:
    """(joints, problem) of ``/skeleton``."""
    if "skeleton" not in f:
        return None, None
    sk = f["skeleton"]
    if not isinstance(sk, h5py.Group):
        return None, "/skeleton is not a group"
    for key in ("joints", "parents", "offsets"):
        if key not in sk or not isinstance(sk[key], h5py.Dataset):
            return None, f"/skeleton lacks dataset {key!r}"
    shapes = {k: sk[k].shape for k in ("joints", "parents", "offsets")}
    n_joints = shapes["joints"][0] if shapes["joints"] else 0
    if n_joints > limit("max_joints"):
        return None, f"/skeleton claims {n_joints:,} joints ({hint('max_joints')})"
    if shapes["parents"] != (n_joints,) or shapes["offsets"] != (n_joints, 3):
        return None, f"/skeleton datasets disagree: {shapes}"
    if sk["joints"].dtype.kind not in "OSU" or sk["parents"].dtype.kind not in "iu" or sk["offsets"].dtype.kind not in "fiu":
        return None, "/skeleton datasets have the wrong types (joints text, parents integers, offsets floats)"
    try:
        skeleton = read_skeleton(sk)
    except ValueError as e:
        return None, f"/skeleton: {printable(e)}"
    if not np.all(np.isfinite(skeleton.offsets)):
        return None, "/skeleton offsets hold NaN or infinite values"
    if len(set(skeleton.joints)) != n_joints:
        return None, "/skeleton names a joint twice"
    return n_joints, None


def read_skeleton(sk: h5py.Group) -> Skeleton:
    joints = [j.decode("utf-8", "replace") if isinstance(j, bytes) else str(j) for j in sk["joints"][()]]
    return Skeleton(joints, sk["parents"][()].tolist(), sk["offsets"][()])


def splits_problem(f: h5py.File, names: set[str]) -> str | None:
    if "splits" not in f:
        return None
    if not isinstance(f["splits"], h5py.Group):
        return "/splits is not a group"
    for split, ds in f["splits"].items():
        if not isinstance(ds, h5py.Dataset) or ds.ndim != 1 or ds.dtype.kind not in "OSU":
            return f"/splits/{printable(split)} is not a list of names"
        missing = [n for n in read_names(ds) if n not in names]
        if missing:
            return f"split {printable(split)!r} names {printable(missing[0])!r}, which is not in the file"
    return member_name_problem(f["splits"], "split")


def read_names(ds: h5py.Dataset) -> list[str]:
    return [n.decode("utf-8", "replace") if isinstance(n, bytes) else str(n) for n in ds[()]]


def structure_problem(f: h5py.File, expected_kind: str | None) -> str | None:
    """The first structural problem of an open file (no per-frame data is read), or ``None``."""
    problem = root_problem(f, expected_kind)
    if problem:
        return problem
    kind = decode_attr(f.attrs["kind"])
    root_name = "streams" if kind == "gestures" else "clips"
    if root_name not in f or not isinstance(f[root_name], h5py.Group):
        return f"has no /{root_name} group"
    root = f[root_name]
    problem = member_name_problem(root, "stream" if kind == "gestures" else "clip")
    if problem:
        return problem
    n_joints = None
    if kind == "mocap":
        n_joints, problem = skeleton_problem(f)
        if problem:
            return problem
        if len(root) and n_joints is None:
            return "has clips but no /skeleton group"
    for name, g in root.items():
        if not isinstance(g, h5py.Group):
            return f"/{root_name}/{printable(name)} is not a group"
        problem = stream_group_problem(g) if kind == "gestures" else clip_group_problem(g, n_joints)
        if problem:
            return printable(problem)
    return splits_problem(f, set(root))


# --- values ---------------------------------------------------------------------------------------
def _time_chunk_problem(g: h5py.Group, start: int, stop: int) -> str | None:
    t = g["t"][max(0, start - 1):stop]
    if np.any(~np.isfinite(t)):
        return f"{g.name}/t holds NaN or infinite values"
    if np.any(np.diff(t) <= 0):
        return f"{g.name}/t is not strictly increasing"
    return None


def _stream_chunk_problem(g: h5py.Group, seg: np.ndarray, start: int, stop: int, edited: bool) -> str | None:
    for dev in ("head", "left", "right"):
        block = g[dev][start:stop]
        if not np.all(np.isfinite(block[:, :3])):
            return f"{g.name}/{dev} positions hold NaN or infinite values"
        q = quat_problem(block[:, 3:], f"{g.name}/{dev} rotations")
        if q:
            return q
    problem = _time_chunk_problem(g, start, stop)
    if problem:
        return problem
    label, _ = labels_in_range(seg, start, stop)
    if not np.array_equal(label, g["label"][start:stop]):
        return f"{g.name}/label does not follow the segment table"
    lo = max(0, start - 1)  # one frame of overlap: the edited-progress rules compare neighbours
    problem = progress_problem(g["progress"][lo:stop], seg, edited, offset=lo)
    return f"{g.name}/{problem}" if problem else None


def _clip_chunk_problem(g: h5py.Group, start: int, stop: int) -> str | None:
    for name in ("joint_pos", "sword", "opponent_sword"):
        if not np.all(np.isfinite(g[name][start:stop])):
            return f"{g.name}/{name} holds NaN or infinite values"
    return quat_problem(g["joint_rot"][start:stop], f"{g.name}/joint_rot") or _time_chunk_problem(g, start, stop)


def values_problem(g: h5py.Group, kind: str) -> str | None:
    """Read the values of a stream or clip in chunks and report the first problem."""
    n = g["t"].shape[0]
    if kind == "gestures":
        seg = np.asarray(g["segments"][()]).astype(SEGMENT_DTYPE)
        edited = bool(decode_attr(g.attrs.get(PROGRESS_EDITED_ATTR, False)))
        step = CHECK_CHUNK_ROWS
        check = lambda a, z: _stream_chunk_problem(g, seg, a, z, edited)  # noqa: E731
    else:
        step = max(1, CHECK_CHUNK_ROWS // max(1, g["joint_pos"].shape[1]))
        check = lambda a, z: _clip_chunk_problem(g, a, z)  # noqa: E731
    for start in range(0, n, step):
        problem = check(start, min(n, start + step))
        if problem:
            return problem
    return None

