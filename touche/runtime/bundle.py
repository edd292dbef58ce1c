"""Model bundles: one folder per training run, loadable without torch.

For each model ``NAME`` a bundle holds ``NAME.safetensors`` (weights, numpy arrays) and
``NAME.json`` (architecture, feature normalisation, classes, rates), and usually ``NAME.onnx``.
Loading reads only safetensors and JSON: nothing in the folder can execute code.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
from safetensors import SafetensorError
from safetensors.numpy import load_file, save_file

from touche import ToucheError
from touche.data import atomic

BUNDLE_FORMAT = "touche-model"
BUNDLE_VERSION = 1


class BundleError(ToucheError):
    def __init__(self, path: str | os.PathLike, problem: str) -> None:
        self.path = str(path)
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
    meta = read_json(meta_path)
    if meta.get("format") != BUNDLE_FORMAT:
        raise BundleError(meta_path, f"not a Touché model description (format={meta.get('format')!r})")
    if int(meta.get("version", -1)) != BUNDLE_VERSION:
        raise BundleError(meta_path, f"bundle version {meta.get('version')} is not supported")
    try:
        tensors = load_file(str(weights_path))
    except (SafetensorError, OSError, ValueError) as e:
        raise BundleError(weights_path, f"cannot read weights: {e}") from None
    return tensors, meta


def write_json(path: str | os.PathLike, obj: Any) -> None:
    path = Path(path)
    tmp = atomic.temp_path_for(path)
    tmp.write_text(json.dumps(obj, indent=2, sort_keys=False, default=_json_default) + "\n")
    atomic.commit(tmp, path)


def read_json(path: str | os.PathLike) -> Any:
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise BundleError(path, "no such file") from None
    except (ValueError, UnicodeDecodeError) as e:
        raise BundleError(path, f"is not valid JSON ({e})") from None


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")
