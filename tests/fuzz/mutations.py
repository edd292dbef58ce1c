"""Hypothesis strategies that damage valid files: bytes, text tokens, HDF5 structure, bundles.

A mutation is a list of small operations drawn by hypothesis (so a failure shrinks to the few
operations that matter) and applied to a copy of a seed by :func:`apply`. Positions are drawn
as fractions of the seed's size, so one strategy fits every seed.

- bytes: set, flip, overwrite with an interesting integer (1, 2, 4 or 8 bytes, either byte
  order), truncate, delete, insert, copy a run elsewhere;
- text (BVH, CSV): replace a token or cell with an edge value (``nan``, ``1e308``, a digit
  string of 5000 characters, a keyword of the format...), delete, duplicate or swap lines;
- HDF5 (gestures and mocap files), through h5py: set or delete attributes (NaN, 1e-300,
  ``"both"``, 1.9, -1, control characters...), poke values into datasets, replace a dataset
  by another dtype or shape (or a huge unallocated one), add soft, external or cyclic links,
  external storage, virtual datasets, other filters, rename members to hostile names;
- bundles: edit any value of the JSON description, poke, retype, reshape, drop or add
  tensors, or damage the weights file's bytes.
"""

from __future__ import annotations

import copy
import json
import shutil
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from hypothesis import strategies as st

_POS = st.floats(0.0, 1.0, exclude_max=True, allow_nan=False)
INTERESTING_INTS = [0, 1, 2, 0x7F, 0x80, 0xFF, 0x7FFF, 0x8000, 0xFFFF, 0x7FFFFFFF, 0x80000000, 0xFFFFFFFF,
                    2**62, 2**63 - 1, 2**64 - 1, 100_000_000, 10**12]

# --- bytes ---------------------------------------------------------------------------------------
_BYTE_OP = st.one_of(
    st.tuples(st.just("set"), _POS, st.integers(0, 255)),
    st.tuples(st.just("set"), _POS, st.integers(0, 255)),
    st.tuples(st.just("flip"), _POS, st.integers(0, 7)),
    st.tuples(st.just("word"), _POS, st.sampled_from([1, 2, 4, 8]), st.sampled_from(INTERESTING_INTS), st.sampled_from("<>")),
    st.tuples(st.just("truncate"), _POS),
    st.tuples(st.just("delete"), _POS, st.integers(1, 64)),
    st.tuples(st.just("insert"), _POS, st.binary(min_size=1, max_size=32)),
    st.tuples(st.just("copy"), _POS, _POS, st.integers(1, 64)),
)
byte_mutations = st.lists(_BYTE_OP, min_size=1, max_size=6)


def apply_bytes(data: bytes, ops: list[tuple]) -> bytes:
    b = bytearray(data)
    for op in ops:
        if not b:
            break
        at = int(op[1] * len(b))
        kind = op[0]
        if kind == "set":
            b[at] = op[2]
        elif kind == "flip":
            b[at] ^= 1 << op[2]
        elif kind == "word":
            size, value, order = op[2], op[3], op[4]
            raw = (value % (1 << (8 * size))).to_bytes(size, "little" if order == "<" else "big")
            b[at:at + size] = raw[: len(b) - at]
        elif kind == "truncate":
            del b[max(1, at):]
        elif kind == "delete":
            del b[at:at + op[2]]
        elif kind == "insert":
            b[at:at] = op[2]
        elif kind == "copy":
            src = int(op[2] * len(b))
            b[at:at + op[3]] = b[src:src + op[3]]
    return bytes(b)


# --- text ----------------------------------------------------------------------------------------
TEXT_VALUES = [
    "nan", "NaN", "inf", "-inf", "-1", "0", "-0", "1e308", "-1e308", "1e-300", "1.5", "7", "100000000",
    "99999999999999999999", "1" * 5000, "", "x", "{", "}", "End", "Site", "JOINT", "ROOT", "CHANNELS", "OFFSET",
    "MOTION", "HIERARCHY", "Frames:", "Frame Time:", "Xrotation", "Yposition", "Zrotation Zrotation", "3", "6", "7",
    "Trajectories", "Model Outputs", "Frame", "Sub Frame", ",", ",,,,,,", "mm", "m", "ft", "deg", "\x00", "a\u202eb",
    "S:A", "-99999", "0.0000001", "1e9", "2e9",
]
_TEXT_OP = st.one_of(
    st.tuples(st.just("token"), _POS, _POS, st.sampled_from(TEXT_VALUES)),
    st.tuples(st.just("token"), _POS, _POS, st.sampled_from(TEXT_VALUES)),
    st.tuples(st.just("token"), _POS, _POS, st.sampled_from(TEXT_VALUES)),
    st.tuples(st.just("number"), _POS, _POS, st.floats(allow_nan=True, allow_infinity=True)),
    st.tuples(st.just("del_line"), _POS),
    st.tuples(st.just("dup_line"), _POS, st.integers(1, 50)),
    st.tuples(st.just("swap_lines"), _POS, _POS),
    st.tuples(st.just("bytes"), st.lists(_BYTE_OP, min_size=1, max_size=2)),
)
text_mutations = st.lists(_TEXT_OP, min_size=1, max_size=5)


def apply_text(data: bytes, ops: list[tuple], sep: str | None) -> bytes:
    """Token operations on lines split by ``sep`` (``None``: white space, ``","``: CSV cells)."""
    lines = data.decode("utf-8", "replace").split("\n")
    for op in ops:
        kind = op[0]
        if kind == "bytes":
            text = apply_bytes("\n".join(lines).encode("utf-8"), op[1])
            lines = text.decode("utf-8", "replace").split("\n")
            continue
        if not lines:
            break
        i = int(op[1] * len(lines))
        if kind in ("token", "number"):
            words = lines[i].split(sep) if lines[i] else [""]
            j = int(op[2] * len(words))
            words[j] = op[3] if kind == "token" else repr(op[3])
            lines[i] = (sep or " ").join(words)
        elif kind == "del_line":
            del lines[i]
        elif kind == "dup_line":
            lines[i:i] = [lines[i]] * op[2]
        elif kind == "swap_lines":
            j = int(op[2] * len(lines))
            lines[i], lines[j] = lines[j], lines[i]
    return "\n".join(lines).encode("utf-8")


# --- HDF5 structure --------------------------------------------------------------------------------
ATTR_VALUES: list[Any] = [
    np.nan, np.inf, -1, 0, 1, 1.9, 1e-300, 1e300, 2, 9, -1.5, 1.0, 90.0, 1.75, "both", "", "right", "left", "\n",
    "a\u202eb", b"\xff\xfe", True, np.array([1, 2]), "[1, 2", "{}", "[]", '["bad"]', "{\"summary\": 1}", '[1, 2]',
    "gestures", "mocap", "touche", "attack", "walk", 10**12, np.uint8(255), np.float32(np.nan), "x" * 1000,
]
ATTR_KEYS = ["format", "schema", "kind", "created", "writer", "classes", "recording", "fps", "subject", "source",
             "started", "height_m", "handedness", "augmented_from", "augment", "progress_edited", "flags", "video",
             "direction", "cleaning"]
NUM_VALUES = [np.nan, np.inf, -np.inf, -1, 0, 2, 9, 1.5, 1e30, -1e30, 255, 1e-30, 100_000]
BAD_NAMES = ["a\nb", "a\u202eb", ".", "x" * 300, " lead", "nul\x00", "\u200bz", "grp/sub"]
_H5_OP = st.one_of(
    st.tuples(st.just("set_attr"), _POS, st.sampled_from(ATTR_KEYS), st.sampled_from(range(len(ATTR_VALUES)))),
    st.tuples(st.just("set_attr"), _POS, st.sampled_from(ATTR_KEYS), st.sampled_from(range(len(ATTR_VALUES)))),
    st.tuples(st.just("del_attr"), _POS, _POS),
    st.tuples(st.just("poke"), _POS, _POS, st.sampled_from(NUM_VALUES)),
    st.tuples(st.just("poke"), _POS, _POS, st.sampled_from(NUM_VALUES)),
    st.tuples(st.just("replace"), _POS, st.sampled_from(["int8", "float64", "str", "compound", "extra_dim", "fewer",
                                                         "scalar", "empty", "huge", "bool", "scaleoffset", "lzf"])),
    st.tuples(st.just("link"), _POS, st.sampled_from(["soft", "dangling", "loop", "external", "hard_cycle"])),
    st.tuples(st.just("external_storage"), _POS),
    st.tuples(st.just("virtual"), _POS),
    st.tuples(st.just("rename"), _POS, st.sampled_from(BAD_NAMES)),
    st.tuples(st.just("resize"), _POS, st.sampled_from([0, 1, 2, 1000, 10**8])),
    st.tuples(st.just("segment"), _POS, st.sampled_from(["start", "stop", "label", "prompted", "flags"]),
              st.sampled_from([-5, -1, 0, 1, 9, 127, 10**6, 2**40])),
    st.tuples(st.just("delete"), _POS),
)
h5_mutations = st.lists(_H5_OP, min_size=1, max_size=4)


def _objects(f: h5py.File) -> list[str]:
    names: list[str] = []
    f.visit(names.append)
    return sorted(names)


def _pick(f: h5py.File, at: float, want=None) -> str | None:
    names = [n for n in _objects(f) if want is None or isinstance(f.get(n), want)]
    return names[int(at * len(names))] if names else None


def _replacement(g: h5py.Group, name: str, old: h5py.Dataset, how: str) -> None:
    n = min(old.shape[0], 1000) if old.shape else 1  # an earlier op may have resized it to 10^8
    tail = old.shape[1:] if old.shape else ()
    del g[name]
    if how in ("int8", "float64", "bool"):
        g.create_dataset(name, data=np.ones((n, *tail), dtype=how))
    elif how == "str":
        g.create_dataset(name, data=np.array(["x"] * n, dtype=object), dtype=h5py.string_dtype())
    elif how == "compound":
        g.create_dataset(name, data=np.zeros(n, dtype=[("a", "<f4"), ("b", "<i8")]))
    elif how == "extra_dim":
        g.create_dataset(name, data=np.zeros((n, *tail, 2), np.float32))
    elif how == "fewer":
        g.create_dataset(name, data=np.zeros((max(0, n - 3), *tail), np.float32))
    elif how == "scalar":
        g.create_dataset(name, data=np.float32(1.0))
    elif how == "empty":
        g.create_dataset(name, shape=None, dtype="f4")
    elif how == "huge":
        g.create_dataset(name, shape=(10**8, *tail), dtype="f4", chunks=(1024, *tail) if tail else (1024,))
    elif how in ("scaleoffset", "lzf"):
        kw = {"scaleoffset": 0} if how == "scaleoffset" else {"compression": "lzf"}
        data = np.zeros((n, *tail), np.int32 if how == "scaleoffset" else np.float32)
        g.create_dataset(name, data=data, chunks=True, **kw)


def _link(f: h5py.File, at: float, how: str, other: Path) -> None:
    group = f[_pick(f, at, h5py.Group) or "/"]
    if how == "soft":
        target = _pick(f, at, h5py.Dataset)
        group[f"link_{how}"] = h5py.SoftLink("/" + target if target else "/")
    elif how == "dangling":
        group["link_dangling"] = h5py.SoftLink("/nowhere/at/all")
    elif how == "loop":
        group["loop_a"] = h5py.SoftLink(group.name.rstrip("/") + "/loop_b")
        group["loop_b"] = h5py.SoftLink(group.name.rstrip("/") + "/loop_a")
    elif how == "external":
        group["link_external"] = h5py.ExternalLink(str(other), "/")
    elif how == "hard_cycle" and group.name != "/":
        group["parent"] = f[group.parent.name]


def _h5_op(f: h5py.File, op: tuple, other: Path) -> None:
    """One structural operation; ``other`` is a file of the case's own that links, external
    storage and virtual sources point at (never the seed: HDF5 may write into it)."""
    kind = op[0]
    if kind == "set_attr":
        obj = f[_pick(f, op[1]) or "/"] if op[1] > 0.05 else f
        obj.attrs[op[2]] = ATTR_VALUES[op[3]]
    elif kind == "del_attr":
        obj = f[_pick(f, op[1]) or "/"] if op[1] > 0.05 else f
        keys = sorted(obj.attrs)
        if keys:
            del obj.attrs[keys[int(op[2] * len(keys))]]
    elif kind == "poke":
        name = _pick(f, op[1], h5py.Dataset)
        ds = f[name] if name else None
        if ds is not None and ds.shape and ds.size and ds.dtype.names is None and ds.dtype.kind in "fiub":
            flat = int(op[2] * ds.size)
            idx = np.unravel_index(flat, ds.shape)
            value = op[3]
            if ds.dtype.kind in "iub":
                value = int(np.clip(np.nan_to_num(value, nan=0, posinf=255, neginf=-1), -128, 255)) if ds.dtype.kind != "b" else bool(value)
            ds[idx] = value
    elif kind == "replace":
        name = _pick(f, op[1], h5py.Dataset)
        if name:
            parent, _, leaf = name.rpartition("/")
            _replacement(f[parent or "/"], leaf, f[name], op[2])
    elif kind == "link":
        _link(f, op[1], op[2], other)
    elif kind == "external_storage":
        name = _pick(f, op[1], h5py.Dataset)
        if name:
            parent, _, leaf = name.rpartition("/")
            n = f[name].shape[0] if f[name].shape else 1
            del f[name]
            f[parent or "/"].create_dataset(leaf, shape=(n,), dtype="u1", external=[(str(other), 0, h5py.h5f.UNLIMITED)])
    elif kind == "virtual":
        name = _pick(f, op[1], h5py.Dataset)
        if name and f[name].shape:
            ds = f[name]
            layout = h5py.VirtualLayout(shape=ds.shape, dtype=ds.dtype)
            layout[...] = h5py.VirtualSource(str(other), name, shape=ds.shape)
            parent, _, leaf = name.rpartition("/")
            del f[name]
            f[parent or "/"].create_virtual_dataset(leaf, layout)
    elif kind == "rename":
        name = _pick(f, op[1], h5py.Group)
        if name and "/" in name:
            parent, _, leaf = name.rpartition("/")
            f.move(name, f"{parent}/{op[2]}")
    elif kind == "resize":
        name = _pick(f, op[1], h5py.Dataset)
        if name and f[name].maxshape and f[name].maxshape[0] is None:
            f[name].resize(op[2], axis=0)
    elif kind == "segment":
        name = _pick(f, op[1], h5py.Dataset)
        segs = [n for n in _objects(f) if n.endswith("/segments")]
        if segs and f[segs[0]].shape and f[segs[0]].shape[0]:
            ds = f[segs[int(op[1] * len(segs))]]
            row = ds[0]
            row[op[2]] = np.array(op[3]).astype(ds.dtype[op[2]])
            ds[0] = row
    elif kind == "delete":
        name = _pick(f, op[1])
        if name:
            del f[name]


def apply_h5(seed: Path, out: Path, ops: list[tuple]) -> None:
    """Copy ``seed`` to ``out`` (and to ``other.h5`` beside it, the target of links and
    external data) and apply the structural operations with h5py (one that h5py itself refuses
    is skipped: the case then tests the others)."""
    shutil.copyfile(seed, out)
    other = out.with_name("other.h5")
    shutil.copyfile(seed, other)
    with h5py.File(out, "r+") as f:
        for op in ops:
            try:
                _h5_op(f, op, other)
            except (ValueError, TypeError, KeyError, RuntimeError, OSError, OverflowError, MemoryError):
                continue


# --- bundles ---------------------------------------------------------------------------------------
JSON_VALUES: list[Any] = [None, True, False, -1, 0, 1, 2, 3, 10**9, 10**18, 1.5, -1e308, 1e308, 1e-300, "x", "NaN", [], [1],
                          [10**9], [0], [-1], [4, 1, 1], [1] * 100, [1.5], {}, {"mean": [0.0]}, "gesture-conv1d",
                          "defence-grid-mlp", [[1]], 4096, 65]
_JSON_OP = st.one_of(
    st.tuples(st.just("json_set"), _POS, st.sampled_from(range(len(JSON_VALUES)))),
    st.tuples(st.just("json_set"), _POS, st.sampled_from(range(len(JSON_VALUES)))),
    st.tuples(st.just("json_del"), _POS),
    st.tuples(st.just("json_text"), st.sampled_from(["nan", "infinity", "nest", "truncate", "bom", "dup"])),
    st.tuples(st.just("tensor_poke"), _POS, _POS, st.sampled_from([np.nan, np.inf, -np.inf, 1e38, 0.0])),
    st.tuples(st.just("tensor_poke"), _POS, _POS, st.sampled_from([np.nan, np.inf, -np.inf, 1e38, 0.0])),
    st.tuples(st.just("tensor_type"), _POS, st.sampled_from(["int32", "float16", "float64", "uint8", "bool"])),
    st.tuples(st.just("tensor_shape"), _POS, st.sampled_from(["drop_row", "add_col", "flatten", "scalar", "empty"])),
    st.tuples(st.just("tensor_drop"), _POS),
    st.tuples(st.just("tensor_add"), st.sampled_from(["convs.2.weight", "convs.7.bias", "W2", "b9", "y_lo", "extra"])),
    st.tuples(st.just("weights_bytes"), st.lists(_BYTE_OP, min_size=1, max_size=3)),
)
bundle_mutations = st.lists(_JSON_OP, min_size=1, max_size=4)


def _paths(obj: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix] if prefix else []
    if isinstance(obj, dict):
        for k in sorted(obj):
            out += _paths(obj[k], (*prefix, k))
    elif isinstance(obj, list) and len(obj) <= 8:
        for i, v in enumerate(obj):
            out += _paths(v, (*prefix, i))
    return out


def _set_path(obj: Any, path: tuple, value: Any, delete: bool = False) -> None:
    for k in path[:-1]:
        obj = obj[k]
    if delete:
        del obj[path[-1]]
    else:
        obj[path[-1]] = value


def _json_text(text: str, how: str) -> str:
    if how == "nan":
        return text.replace("0.1", "NaN", 1).replace("1.5", "NaN", 1)
    if how == "infinity":
        return text.replace("1.5", "Infinity", 1)
    if how == "nest":
        return "[" * 100_000 + "]" * 100_000
    if how == "truncate":
        return text[: len(text) // 2]
    if how == "bom":
        return "\ufeff" + text
    return text.replace('"model"', '"model": "x", "model"', 1)  # a duplicated key


def _tensor_op(t: dict[str, np.ndarray], op: tuple) -> None:
    keys = sorted(t)
    if not keys:
        return
    key = keys[int(op[1] * len(keys))] if op[0] != "tensor_add" else None
    kind = op[0]
    if kind == "tensor_poke" and t[key].size:
        arr = t[key].copy()
        arr.reshape(-1)[int(op[2] * arr.size)] = op[3]
        t[key] = arr
    elif kind == "tensor_type":
        t[key] = t[key].astype(op[2])
    elif kind == "tensor_shape":
        a = t[key]
        t[key] = {"drop_row": a[:-1], "add_col": np.concatenate([a, a[..., :1]], axis=-1) if a.ndim else a,
                  "flatten": a.reshape(-1), "scalar": np.float32(1.0).reshape(()), "empty": a[:0]}[op[2]]
    elif kind == "tensor_drop":
        del t[key]
    elif kind == "tensor_add":
        t[op[1]] = np.ones((3, 4, 2), np.float32)


def _bundle_op(meta: dict, tensors: dict[str, np.ndarray], op: tuple) -> None:
    if op[0] in ("json_set", "json_del"):
        paths = _paths(meta)
        if paths:
            value = copy.deepcopy(JSON_VALUES[op[2]]) if op[0] == "json_set" else None  # never a shared list
            _set_path(meta, paths[int(op[1] * len(paths))], value, delete=op[0] == "json_del")
    else:
        with np.errstate(all="ignore"):
            _tensor_op(tensors, op)


def apply_bundle(seed_run: Path, out_run: Path, ops: list[tuple]) -> None:
    """Copy the run folder and apply the description, tensor and byte operations."""
    from safetensors.numpy import load_file, save_file

    shutil.copytree(seed_run, out_run, copy_function=shutil.copyfile)  # writable copies of read-only seeds
    meta_path = next(out_run.glob("*.json"))
    weights_path = next(out_run.glob("*.safetensors"))
    meta = json.loads(meta_path.read_text())
    tensors = load_file(str(weights_path))
    text_op, byte_ops = None, []
    for op in ops:
        if op[0] == "json_text":
            text_op = op[1]
        elif op[0] == "weights_bytes":
            byte_ops += op[1]
        else:
            try:
                _bundle_op(meta, tensors, op)
            except (ValueError, TypeError, KeyError, IndexError, OverflowError):
                continue  # an operation that does not apply to what earlier ones left
    text = json.dumps(meta)
    meta_path.write_text(_json_text(text, text_op) if text_op else text)
    save_file({k: np.ascontiguousarray(v) for k, v in tensors.items()}, str(weights_path))
    if byte_ops:
        weights_path.write_bytes(apply_bytes(weights_path.read_bytes(), byte_ops))
