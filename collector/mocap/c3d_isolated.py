"""Reading a C3D with another library (ezc3d, or the pure-Python ``c3d`` package) in a
short-lived child process, so that what the library does with a hostile file (a segmentation
fault in ezc3d, an allocation of gigabytes, half a minute of work) cannot reach the caller.

The child (``python -m collector.mocap.c3d_isolated READER FILE OUTDIR MEMORY_BYTES``) caps its
own address space (``resource.RLIMIT_AS``), reads the file, writes the arrays as ``.npy`` files
in OUTDIR and prints one line of JSON: the rate, the first frame, the parameters and the shape
of each array, or ``{"ok": false, "error": "..."}``. The parent waits at most a time limit that
grows with the file, loads the arrays without pickle (``allow_pickle=False``) and checks every
shape against what the child announced. A crash, a timeout or anything unexpected becomes a
:class:`~collector.mocap.c3d_format.C3DFormatError` with one line.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from collector.mocap.c3d_format import PROCESSORS, C3DContent, C3DFormatError

READERS = ("ezc3d", "c3d")
BASE_TIMEOUT_S = 5.0
SECONDS_PER_MB = 0.2
BASE_MEMORY = 2 << 30
MEMORY_PER_FILE_BYTE = 40
MAX_PARAM_JSON = 64 << 20


def time_limit(path: str | os.PathLike) -> float:
    """Seconds a library may take on this file before it is given up."""
    return BASE_TIMEOUT_S + SECONDS_PER_MB * os.path.getsize(path) / 1e6


def read_isolated(path: str | os.PathLike, reader: str, timeout: float | None = None) -> C3DContent:
    """The file read by ``reader`` ("ezc3d" or "c3d") in a child process."""
    if reader not in READERS:
        raise ValueError(f"reader must be one of {READERS}, not {reader!r}")
    path = Path(path)
    limit = time_limit(path) if timeout is None else timeout
    memory = BASE_MEMORY + MEMORY_PER_FILE_BYTE * os.path.getsize(path)
    root = str(Path(__file__).resolve().parents[2])
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([root, os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    with tempfile.TemporaryDirectory(prefix="touche-c3d-") as out:
        cmd = [sys.executable, "-m", "collector.mocap.c3d_isolated", reader, str(path), out, str(memory)]
        try:
            done = subprocess.run(cmd, check=False, capture_output=True, timeout=limit, env=env, stdin=subprocess.DEVNULL)
        except subprocess.TimeoutExpired:
            raise C3DFormatError(f"{reader} took more than {limit:.0f} s", corrupt=False) from None
        if done.returncode < 0:
            raise C3DFormatError(f"{reader} crashed (signal {-done.returncode})", corrupt=False)
        lines = done.stdout.decode("utf-8", "replace").strip().splitlines()
        try:
            doc = json.loads(lines[-1]) if lines and len(lines[-1]) < MAX_PARAM_JSON else None
        except json.JSONDecodeError:
            doc = None
        if not isinstance(doc, dict):
            tail = done.stderr.decode("utf-8", "replace").strip().splitlines()
            raise C3DFormatError(f"{reader} failed ({tail[-1][:200] if tail else f'exit {done.returncode}'})", corrupt=False)
        if not doc.get("ok"):
            raise C3DFormatError(f"{reader}: {str(doc.get('error', 'failed'))[:300]}", corrupt=False)
        return _content(doc, Path(out), reader)


def _load(folder: Path, name: str, shape: list[int]) -> np.ndarray:
    a = np.load(folder / f"{name}.npy", allow_pickle=False)
    if a.dtype != np.float64 or list(a.shape) != list(shape):
        raise C3DFormatError(f"the child's {name} array is {a.dtype} {a.shape}, not float64 {tuple(shape)}", corrupt=False)
    return a


def _content(doc: dict[str, Any], folder: Path, reader: str) -> C3DContent:
    try:
        shapes = doc["arrays"]
        T, M = int(shapes["xyz"][0]), int(shapes["xyz"][1])
        xyz = _load(folder, "xyz", [T, M, 3])
        res = _load(folder, "residuals", [T, M])
        rot = _load(folder, "rotations", shapes["rotations"]) if "rotations" in shapes else None
        params: dict[str, dict[str, Any]] = {}
        for g, grp in doc["params"].items():  # names are case-insensitive in C3D: the first wins
            dst = params.setdefault(str(g).upper(), {})
            for n, v in grp.items():
                dst.setdefault(str(n).upper(), _param(v))
        return C3DContent(
            processor=str(doc["processor"]),
            storage=str(doc["storage"]),
            scale=float(doc["scale"]),
            rate=float(str(np.float32(doc["rate"]))),
            first_frame=int(doc["first_frame"]),
            params=params,
            xyz=xyz,
            residuals=res,
            analog_per_frame=int(doc.get("analog_per_frame", 0)),
            rotations=rot,
            reader=reader,
        )
    except (KeyError, TypeError, ValueError, OSError) as e:
        raise C3DFormatError(f"{reader} gave an unreadable answer ({type(e).__name__}: {e})", corrupt=False) from None


def _param(v: Any) -> Any:
    if isinstance(v, list) and all(isinstance(x, str) for x in v):
        return [str(x) for x in v]
    return np.asarray(v, dtype=np.float64).reshape(-1)


# --- the child -----------------------------------------------------------------------------
def _jsonable(v: Any) -> Any:
    if isinstance(v, str):
        return [v]
    if isinstance(v, (list, tuple)) and all(isinstance(x, str) for x in v):
        return [str(x) for x in v]
    a = np.asarray(v)
    if a.dtype.kind in "US":
        return [str(x) for x in a.reshape(-1)]
    return [float(x) for x in a.astype(np.float64).reshape(-1)]


def _processor_byte(path: str) -> str:
    with open(path, "rb") as f:
        first = f.read(1)
        f.seek(max(first[0] - 1, 0) * 512 + 3 if first else 3)
        b = f.read(1)
    return PROCESSORS.get(b[0], "intel") if b else "intel"


def _via_ezc3d(path: str) -> dict[str, Any]:
    import ezc3d

    c = ezc3d.c3d(path)
    pts = np.asarray(c["data"]["points"], dtype=np.float64)  # (4, M, T)
    res = np.asarray(c["data"]["meta_points"]["residuals"], dtype=np.float64)  # (1, M, T)
    xyz = np.ascontiguousarray(np.transpose(pts[:3], (2, 1, 0)))
    h = c["header"]["points"]
    params = {}
    for g, grp in c["parameters"].items():
        if g.startswith("__"):
            continue
        params[g] = {n: _jsonable(p["value"]) for n, p in grp.items() if not n.startswith("__")}
    proc = _processor_byte(path)
    scale = params.get("POINT", {}).get("SCALE", [-1.0])
    out = {
        "rate": float(h["frame_rate"]),
        "first_frame": int(h["first_frame"]) + 1,
        "processor": proc,
        "scale": float(scale[0]) if scale else -1.0,
        "params": params,
        "xyz": xyz,
        "residuals": np.ascontiguousarray(res[0].T) if res.size else np.zeros(xyz.shape[:2]),
    }
    rot = c["data"].get("rotations") if hasattr(c["data"], "get") else None
    if rot is not None and np.asarray(rot).size:
        out["rotations"] = np.ascontiguousarray(np.transpose(np.asarray(rot, dtype=np.float64), (3, 2, 0, 1)))
    return out


def _package_value(p: Any) -> list:
    """A parameter of the ``c3d`` package as a list. Its ``*_array`` accessors assert on scalar
    parameters (no dimensions, e.g. Vicon's ``POINT:LONG_FRAMES``): those go through ``*_value``."""
    scalar = len(p.dimensions) == 0
    if p.bytes_per_element == -1:
        strings = np.asarray(p.string_array).reshape(-1) if len(p.dimensions) > 1 else [p.string_value]
        return [str(x).rstrip(" \x00") for x in strings]
    if p.bytes_per_element == 4:
        arr = p.float_value if scalar else p.float_array
    elif p.bytes_per_element == 2:
        arr = p.int16_value if scalar else p.int16_array
    else:
        arr = p.int8_value if scalar else p.int8_array
    return [float(x) for x in np.asarray(arr).reshape(-1)]


def _via_c3d_package(path: str) -> dict[str, Any]:
    import c3d as c3dpkg

    with open(path, "rb") as handle, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = c3dpkg.Reader(handle)
        frames = [p.copy() for _, p, _ in reader.read_frames(copy=False)]
        params: dict[str, dict[str, Any]] = {}
        for gname, grp in reader.group_items():
            params[gname] = {}
            for pname, p in grp.param_items():
                params[gname][pname] = _package_value(p)
        m = len(frames[0]) if frames else int(reader.point_used)
        arr = np.stack(frames).astype(np.float64) if frames else np.zeros((0, m, 5))
        return {
            "rate": float(reader.point_rate),
            "first_frame": int(reader.first_frame),
            "processor": _processor_byte(path),
            "scale": float(reader.point_scale),
            "params": params,
            "xyz": np.ascontiguousarray(arr[..., :3]),
            "residuals": np.ascontiguousarray(arr[..., 3]),
        }


def _child(reader: str, path: str, out: str, memory: int) -> int:
    resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
    try:
        got = _via_ezc3d(path) if reader == "ezc3d" else _via_c3d_package(path)
        arrays = {}
        for key in ("xyz", "residuals", "rotations"):
            if key in got:
                np.save(Path(out) / f"{key}.npy", np.asarray(got.pop(key), dtype=np.float64), allow_pickle=False)
                arrays[key] = list(np.load(Path(out) / f"{key}.npy", mmap_mode="r").shape)
        got["storage"] = "float" if got["scale"] < 0 else "integer"
        print(json.dumps({"ok": True, "arrays": arrays, **got}))
        return 0
    except BaseException as e:  # the child reports every failure, MemoryError included, as one line
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        print(json.dumps({"ok": False, "error": f"{type(e).__name__}: {msg}"}))
        return 1


if __name__ == "__main__":
    raise SystemExit(_child(sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])))
