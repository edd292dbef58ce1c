"""HDF5 attribute coding of schema v1: JSON text for structured values, plain values otherwise."""

from __future__ import annotations

import json
from typing import Any

import h5py
import numpy as np


def encode_attr(value: Any) -> Any:
    if isinstance(value, (dict, list, tuple)):
        return json.dumps(value)
    if value is None:
        return ""
    return value


def decode_attr(value: Any) -> Any:
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, str) and value[:1] in "{[":
        try:
            return json.loads(value)
        except (ValueError, RecursionError):
            return value
    return value


def read_attrs(obj: h5py.HLObject) -> dict[str, Any]:
    return {k: decode_attr(v) for k, v in obj.attrs.items()}


def is_number(value: Any) -> bool:
    """A real scalar (int or float, not bool), as read back by :func:`decode_attr`."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)
