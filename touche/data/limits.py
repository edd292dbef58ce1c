"""The limits that keep a hostile or damaged file from taking the machine (``docs/security.md``).

Every reader checks the sizes a file claims against the bytes the file really holds and
against these limits *before* it allocates. Each limit can be raised for one run with an
environment variable ``TOUCHE_<NAME>`` (``TOUCHE_MAX_FRAMES=200000000 touche info big.h5``);
:func:`limit` reads it at the moment of the check, so a test or a tool can change it too.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from touche import ToucheError


@dataclass(frozen=True)
class Limit:
    default: float
    doc: str
    integer: bool = True


LIMITS: dict[str, Limit] = {
    # --- HDF5 datasets (gestures and mocap files) ---
    "max_frames": Limit(100_000_000, "frames of one stream or clip (~300 h at 90 fps)"),
    "max_joints": Limit(1000, "joints of a mocap skeleton"),
    "max_objects": Limit(100_000, "groups, datasets and links in one HDF5 file"),
    "max_attributes": Limit(1000, "attributes on one HDF5 object"),
    "max_attribute_bytes": Limit(16 << 20, "bytes of one HDF5 attribute"),
    "max_chunk_bytes": Limit(128 << 20, "bytes of one HDF5 chunk once decompressed"),
    "max_compression_ratio": Limit(1100, "decompressed / stored bytes of a compressed dataset (deflate cannot exceed ~1032)"),
    "hdf5_timeout_s": Limit(20.0, "seconds the isolated first read of an HDF5 file may take, plus 1 s per 5 MB", integer=False),
    "hdf5_memory_mb": Limit(2048, "MB of memory the isolated first read of an HDF5 file may use"),
    # --- motion files ---
    "max_motion_file_bytes": Limit(2 << 30, "bytes of one BVH or Nexus CSV file"),
    "max_bvh_joint_frames": Limit(50_000_000, "joints x frames of one BVH (about 3 GB of arrays)"),
    "max_csv_cells": Limit(200_000_000, "cells of one Nexus CSV section (frames x columns)"),
    "max_subframes": Limit(1000, "sub-frames per frame of a Nexus CSV section"),
    # --- model bundles ---
    "max_bundle_bytes": Limit(1 << 30, "bytes of one model's weights file"),
    "max_json_bytes": Limit(64 << 20, "bytes of one model description (JSON)"),
    "max_dilation": Limit(4096, "dilation of one gesture-network layer"),
    "max_kernel_size": Limit(64, "taps of one gesture-network layer"),
    "max_layers": Limit(64, "layers of one network"),
    "max_grid_points": Limit(4096, "grid points of the defence network"),
    "max_streaming_weights": Limit(32_000_000, "weights the streaming gesture network lays out (span x channels in x out)"),
    "max_network_weights": Limit(200_000_000, "weights of one network, all layers"),
    "max_weight": Limit(1e4, "magnitude of one model weight or normalisation value (trained ones are near 1)", integer=False),
}


class LimitError(ToucheError):
    """A limit set in the environment that is not a positive number."""


def limit(name: str) -> float:
    """The value of limit ``name`` (``TOUCHE_<NAME>`` in the environment, else the default)."""
    spec = LIMITS[name]
    raw = os.environ.get(f"TOUCHE_{name.upper()}")
    if raw is None or not raw.strip():
        return int(spec.default) if spec.integer else float(spec.default)
    try:
        value = float(raw)
    except ValueError:
        raise LimitError(f"TOUCHE_{name.upper()}={raw!r} is not a number") from None
    if not value > 0 or value == float("inf"):
        raise LimitError(f"TOUCHE_{name.upper()}={raw!r} must be a positive finite number")
    return int(value) if spec.integer else value


def hint(name: str) -> str:
    """How to raise limit ``name``, for an error message."""
    return f"set TOUCHE_{name.upper()} to raise the limit of {limit(name):,}"
