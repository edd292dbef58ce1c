"""Data model and HDF5 store of schema v1 (``datasets/SCHEMA.md``)."""

from touche.data.gestures import (
    GestureStream,
    empty_segments,
    labels_from_segments,
    make_segments,
    segments_from_button,
)
from touche.data.live import LiveStreamWriter, recover
from touche.data.mocap import MocapClip
from touche.data.schema import (
    CLASSES,
    CLIP_KINDS,
    DEVICES,
    N_CLASSES,
    SEGMENT_DTYPE,
    FrameFlag,
    SegmentFlag,
    class_index,
)
from touche.data.store import Dataset, DatasetError
from touche.skeleton import Skeleton, default_skeleton

__all__ = [
    "CLASSES",
    "CLIP_KINDS",
    "DEVICES",
    "N_CLASSES",
    "SEGMENT_DTYPE",
    "Dataset",
    "DatasetError",
    "FrameFlag",
    "GestureStream",
    "LiveStreamWriter",
    "MocapClip",
    "SegmentFlag",
    "Skeleton",
    "class_index",
    "default_skeleton",
    "empty_segments",
    "labels_from_segments",
    "make_segments",
    "recover",
    "segments_from_button",
]
