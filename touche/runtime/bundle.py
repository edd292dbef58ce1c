"""Model bundles: one folder per training run, loadable without torch.

For each model ``NAME`` a bundle holds ``NAME.safetensors`` (weights, numpy arrays) and
``NAME.json`` (architecture, feature normalisation, classes, rates), and usually ``NAME.onnx``.
Loading reads only safetensors and JSON: nothing in the folder can execute code.

A bundle is a file from anywhere: :func:`load_model` checks both files' sizes against
``max_json_bytes`` / ``max_bundle_bytes`` before reading them and refuses weights that are not
floating point, hold NaN or infinite values or values beyond ``max_weight``. The
model loaders then check every architecture number against the tensors with the helpers
below (:func:`meta_int`, :func:`meta_float`, :func:`tensor`) before anything is allocated from
those numbers, so a tampered ``dilations`` can neither drop a layer nor ask for 22 GiB.
"""

from __future__ import annotations

import json
import math
import numbers
import os
from pathlib import Path
from typing import Any

import numpy as np
from safetensors import SafetensorError
from safetensors.numpy import load_file, save_file

from touche import ToucheError
from touche.data import atomic
from touche.data.limits import hint, limit

BUNDLE_FORMAT = "touche-model"
BUNDLE_VERSION = 1


class BundleError(ToucheError):
    def __init__(self, path: str | os.PathLike, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{path}: {problem}")


def save_model(run_dir: str | os.PathLike, name: str, tensors: dict[str, np.ndarray], meta: dict[str, Any]) -> Path:
    """Write ``NAME.safetensors`` and ``NAME.json`` into ``run_dir``, each atomically."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    weights = run_dir / f"{name}.safetensors"
    tmp = atomic.temp_path_for(weights)
    save_file({k: np.ascontiguousarray(v) for k, v in tensors.items()}, str(tmp))
    atomic.commit(tmp, weights)
    meta = {"format": BUNDLE_FORMAT, "version": BUNDLE_VERSION, "name": name, **meta}
    write_json(run_dir / f"{name}.json", meta)
    return weights


def load_model(run_dir: str | os.PathLike, name: str) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Weights and metadata of model ``name`` in ``run_dir`` (no torch, no code execution)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise BundleError(run_dir, "no such run folder")
    meta_path, weights_path = run_dir / f"{name}.json", run_dir / f"{name}.safetensors"
    for p in (meta_path, weights_path):
        if not p.is_file():
            raise BundleError(p, f"missing: the run holds no trained {name!r} model")
    meta = read_json(meta_path)  # NaN may stand in a training summary; every number used is checked
    if not isinstance(meta, dict):
        raise BundleError(meta_path, "is not a JSON object")
    if meta.get("format") != BUNDLE_FORMAT:
        raise BundleError(meta_path, f"not a Touché model description (format={meta.get('format')!r})")
    if meta.get("version") != BUNDLE_VERSION or isinstance(meta.get("version"), bool):
        raise BundleError(meta_path, f"bundle version {meta.get('version')!r} is not supported")
    _check_size(weights_path, "max_bundle_bytes")
    try:
        tensors = load_file(str(weights_path))
    except (SafetensorError, OSError, ValueError, TypeError, KeyError) as e:
        raise BundleError(weights_path, f"cannot read weights: {str(e).splitlines()[0] if str(e) else type(e).__name__}") from None
    check_tensors(tensors, weights_path)
    return tensors, meta


def check_tensors(tensors: dict[str, np.ndarray], path: str | os.PathLike) -> None:
    """Every tensor floating point, finite and within ±``max_weight``, or :class:`BundleError`."""
    bound = limit("max_weight")
    for key, value in tensors.items():
        if value.dtype.kind != "f":
            raise BundleError(path, f"tensor {key!r} has dtype {value.dtype}; model weights are floating point")
        if not np.all(np.isfinite(value)):
            raise BundleError(path, f"tensor {key!r} holds NaN or infinite values: the model is broken (retrain it)")
        if value.size and np.max(np.abs(value)) > bound:
            raise BundleError(path, f"tensor {key!r} holds values beyond ±{bound:g}: not a trained model ({hint('max_weight')})")


def _check_size(path: Path, limit_name: str) -> None:
    size = path.stat().st_size
    if size > limit(limit_name):
        raise BundleError(path, f"is {size:,} bytes ({hint(limit_name)})")


# --- checking a description against its tensors ---------------------------------------------------
def meta_int(d: Any, key: str, lo: int, hi: int, where: str) -> int:
    """``d[key]`` as an integer in ``lo..hi``, or :class:`BundleError` naming ``where``."""
    value = d.get(key) if isinstance(d, dict) else None
    if not _is_int(value) or not lo <= value <= hi:
        raise BundleError(where, f"{key} must be an integer in {lo}..{hi:,}, not {value!r}")
    return int(value)


def meta_float(d: Any, key: str, lo: float, hi: float, where: str, *, default: float | None = None) -> float:
    """``d[key]`` as a finite number in ``lo..hi`` (``default`` when absent and given)."""
    value = d.get(key, default) if isinstance(d, dict) else None
    if not (_is_real(value) and lo <= value <= hi):
        raise BundleError(where, f"{key} must be a number in {lo:g}..{hi:g}, not {value!r}")
    return float(value)


def meta_dict(d: Any, key: str, where: str) -> dict[str, Any]:
    value = d.get(key) if isinstance(d, dict) else None
    if not isinstance(value, dict):
        raise BundleError(where, f"{key} must be a JSON object")
    return value


MIN_SCALE = 1e-6  # the smallest standard deviation or size a model may divide by


def meta_vector(d: Any, key: str, n: int, where: str, *, positive: bool = False) -> np.ndarray:
    """``d[key]`` as ``n`` finite numbers (at least ``MIN_SCALE`` if ``positive``)."""
    value = d.get(key) if isinstance(d, dict) else None
    ok = isinstance(value, list) and len(value) == n and all(_is_real(v) and (v >= MIN_SCALE or not positive) for v in value)
    if not ok:
        what = f"numbers of at least {MIN_SCALE:g}" if positive else "finite numbers"
        raise BundleError(where, f"{key} must be a list of {n} {what}")
    return np.asarray(value, np.float64)


def _is_int(v: Any) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, (bool, np.bool_))


def _is_real(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_)) and math.isfinite(v)


def tensor(tensors: dict[str, np.ndarray], key: str, shape: tuple[int, ...], where: str) -> np.ndarray:
    """The tensor ``key`` if it has exactly ``shape``, or :class:`BundleError`."""
    if key not in tensors:
        raise BundleError(where, f"lacks the tensor {key!r}")
    value = tensors[key]
    if tuple(value.shape) != tuple(shape):
        raise BundleError(where, f"tensor {key!r} has shape {tuple(value.shape)}, the description says {tuple(shape)}")
    return value


def write_json(path: str | os.PathLike, obj: Any) -> None:
    atomic.write_text(path, json.dumps(obj, indent=2, sort_keys=False, default=_json_default) + "\n")


def read_json(path: str | os.PathLike) -> Any:
    """A JSON file of at most ``max_json_bytes``."""
    path = Path(path)
    try:
        _check_size(path, "max_json_bytes")
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise BundleError(path, "no such file") from None
    except IsADirectoryError:
        raise BundleError(path, "is a folder, not a JSON file") from None
    except (ValueError, UnicodeDecodeError, RecursionError) as e:
        raise BundleError(path, f"is not valid JSON ({str(e).splitlines()[0] if str(e) else type(e).__name__})") from None


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")
