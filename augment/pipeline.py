"""The N-times pipeline: originals plus ``factor`` perturbed copies of each stream, with provenance.

Each copy draws its parameters from its own generator, seeded from (seed, stream name, copy
index), so a copy does not depend on which other streams are in the file or in which order
they are processed. A copy records ``augmented_from`` (its original's name) and ``augment``
(the parameters it drew, which :func:`apply_params` turns back into the same copy).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from augment import spatial, speed
from augment.config import ORDER, load_config
from touche import ToucheError
from touche.data import Dataset, DatasetError, GestureStream
from touche.data.store import default_writer

DRAW: dict[str, Callable] = {
    "speed": speed.speed,
    "scale": spatial.scale,
    "trajectory": spatial.trajectory,
    "height": spatial.height,
    "orientation": spatial.orientation,
}
APPLY: dict[str, Callable] = {
    "speed": speed.apply_speed,
    "scale": spatial.apply_scale,
    "trajectory": spatial.apply_trajectory,
    "height": spatial.apply_height,
    "orientation": spatial.apply_orientation_deg,
}
COPY_SUFFIX = "_aug"


def copy_name(name: str, index: int) -> str:
    """Name of copy ``index`` (1-based) of stream ``name``: ``NAME_aug01``."""
    return f"{name}{COPY_SUFFIX}{index:02d}"


def copy_rng(seed: int, name: str, index: int) -> np.random.Generator:
    """The generator of one copy, from (seed, stream name, copy index) only."""
    digest = int.from_bytes(hashlib.sha256(name.encode("utf-8")).digest()[:8], "little")
    return np.random.default_rng([int(seed), digest, int(index)])


def perturb(stream: GestureStream, rng: np.random.Generator, cfg: dict[str, Any] | None = None) -> tuple[GestureStream, dict]:
    """Every enabled perturbation in ``ORDER``; returns (stream, {perturbation: params})."""
    cfg = cfg or load_config()
    params: dict[str, Any] = {}
    for key in ORDER:
        if cfg[key].get("enabled", True):
            stream, params[key] = DRAW[key](stream, rng, cfg[key])
    return stream, params


def apply_params(stream: GestureStream, params: dict[str, Any]) -> GestureStream:
    """Re-apply the recorded ``augment`` parameters of a copy to its original."""
    for key in ORDER:
        if key in params:
            stream = APPLY[key](stream, **params[key])
    return stream


def augment_stream(stream: GestureStream, index: int, *, seed: int = 0, cfg: dict[str, Any] | None = None) -> GestureStream:
    """Copy ``index`` (1-based) of ``stream``, named and with its provenance."""
    out, params = perturb(stream, copy_rng(seed, stream.name, index), cfg)
    return out.replace(
        name=copy_name(stream.name, index),
        source="augment",
        augmented_from=stream.name,
        augment={"seed": int(seed), "copy": int(index), **params},
    )


def _check_originals(src: Path, ds_in: Dataset, names: list[str], factor: int) -> None:
    """The input holds originals only, and no stream is named like a copy to be made."""
    already = [n for n in names if ds_in.info(n).get("augmented_from")]
    if already:
        raise DatasetError(src, f"already holds {len(already)} augmented copies (first {already[0]!r}); augment the file of originals")
    taken = set(names)
    for n in names:
        clash = next((copy_name(n, i) for i in range(1, factor + 1) if copy_name(n, i) in taken), None)
        if clash:
            raise DatasetError(src, f"stream {clash!r} would clash with a copy of {n!r}")


def _write_splits(ds_out: Dataset, splits: dict[str, list[str]], copies: dict[str, list[str]],
                  seed: int) -> dict[str, int]:
    """Each copy joins its original's splits, or splits are made; returns the split sizes."""
    if splits:
        for split, members in splits.items():
            ds_out.set_split(split, [m for n in members for m in (n, *copies.get(n, []))])
        return {k: len(v) for k, v in ds_out.splits().items()}
    return {k: len(v) for k, v in ds_out.make_splits(seed=seed).items()}


def augment_file(
    src: str | Path,
    dst: str | Path,
    *,
    factor: int = 6,
    seed: int = 0,
    config: str | Path | dict | None = None,
    overwrite: bool = False,
    progress: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Write ``dst``: every stream of ``src`` and ``factor`` perturbed copies of each.

    Splits: when ``src`` has splits, each copy joins its original's splits; otherwise splits
    are made with ``Dataset.make_splits(seed=seed)``, which keeps copies with their original.
    ``progress(frames)`` is called after each written stream with its frame count. Returns a
    report (streams, copies, frames written, splits).
    """
    src, dst = Path(src), Path(dst)
    if factor < 0:
        raise ToucheError(f"--factor must be 0 or more, not {factor}")
    if seed < 0:
        raise ToucheError(f"--seed must be 0 or more, not {seed}")
    if src.resolve() == dst.resolve():
        raise DatasetError(dst, "is the input file; write the augmented dataset to another file")
    cfg = config if isinstance(config, dict) else load_config(config)
    with Dataset.open(src, kind="gestures") as ds_in:
        names = ds_in.names()
        splits = ds_in.splits()
        _check_originals(src, ds_in, names, factor)
        copies: dict[str, list[str]] = {}
        frames_out = 0
        with Dataset.create(dst, "gestures", writer=default_writer("touche augment"), overwrite=overwrite) as ds_out:
            for name in names:
                stream = ds_in.read_stream(name)
                ds_out.write_stream(stream)
                frames_out += stream.n_frames
                if progress:
                    progress(stream.n_frames)
                copies[name] = []
                for i in range(1, factor + 1):
                    copy = augment_stream(stream, i, seed=seed, cfg=cfg)
                    ds_out.write_stream(copy)
                    copies[name].append(copy.name)
                    frames_out += copy.n_frames
                    if progress:
                        progress(stream.n_frames)
            out_splits = _write_splits(ds_out, splits, copies, seed)
    return {
        "streams": len(names),
        "copies": sum(len(v) for v in copies.values()),
        "frames": frames_out,
        "splits": out_splits,
        "splits_made": not splits,
    }
