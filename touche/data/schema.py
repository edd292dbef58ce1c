"""Constants of dataset schema v1 (``datasets/SCHEMA.md`` is the written contract).

Names here are the contract: add fields, never rename them.
"""

from __future__ import annotations

import enum

import numpy as np

FORMAT = "touche"
SCHEMA_VERSION = 1
KINDS = ("gestures", "mocap")

# Gesture classes in ARCHITECTURE.md's order: the name is the direction in which the blade
# travels, as the player sees it.
CLASSES = (
    "none",
    "up",
    "up_right",
    "right",
    "down_right",
    "down",
    "down_left",
    "left",
    "up_left",
)
N_CLASSES = len(CLASSES)

# Unit direction of each class in the player's view plane: (right, up).
CLASS_DIRECTIONS = {
    1: (0.0, 1.0),
    2: (0.70710678, 0.70710678),
    3: (1.0, 0.0),
    4: (0.70710678, -0.70710678),
    5: (0.0, -1.0),
    6: (-0.70710678, -0.70710678),
    7: (-1.0, 0.0),
    8: (-0.70710678, 0.70710678),
}

DEVICES = ("head", "left", "right")
GESTURE_FPS = 90.0
MOCAP_FPS = 30.0
CLIP_KINDS = ("defence", "attack", "walk", "idle")
HANDEDNESS = ("right", "left")

# Per-frame datasets of a gestures stream: name -> (dtype, trailing shape).
STREAM_FRAME_FIELDS: dict[str, tuple[np.dtype, tuple[int, ...]]] = {
    "t": (np.dtype("<f8"), ()),
    "head": (np.dtype("<f4"), (7,)),
    "left": (np.dtype("<f4"), (7,)),
    "right": (np.dtype("<f4"), (7,)),
    "tracked": (np.dtype("?"), (3,)),
    "button": (np.dtype("?"), ()),
    "label": (np.dtype("i1"), ()),
    "progress": (np.dtype("<f4"), ()),
}
# Optional per-frame datasets (added in v1 without breaking readers).
STREAM_OPTIONAL_FRAME_FIELDS: dict[str, tuple[np.dtype, tuple[int, ...]]] = {
    "frame_flags": (np.dtype("u1"), ()),
}

SEGMENT_DTYPE = np.dtype(
    [
        ("start", "<i8"),
        ("stop", "<i8"),
        ("label", "i1"),
        ("prompted", "i1"),
        ("flags", "<u4"),
    ]
)

# Per-frame datasets of a mocap clip: name -> (dtype, trailing shape, J stands for joints).
CLIP_FRAME_FIELDS = ("t", "joint_pos", "joint_rot", "sword", "opponent_sword")

# Plausible physical values (stream and clip attributes outside them are refused as damaged)
FPS_RANGE = (1.0, 10_000.0)  # Hz
HEIGHT_RANGE_M = (0.5, 3.0)  # a player's body height
QUAT_TOLERANCE = 1e-3  # |norm - 1| allowed for stored quaternions (float32 storage)


class SegmentFlag(enum.IntFlag):
    """Bits of ``segments['flags']``."""

    TOO_SHORT = 1  # press shorter than the session's minimum
    TOO_LONG = 2  # press longer than the session's maximum
    DEVICE_LOST = 4  # a device disconnected during the take
    TRACKING_LOST = 8  # tracking was lost during the take
    BAD = 16  # marked bad by a curator
    REDO = 32  # superseded: the user asked to redo this take
    INCOMPLETE = 64  # the recording stopped while the button was held
    WRONG_DIRECTION = 128  # the performer struck another direction than prompted (known to a
    #                         generator or set by a curator)
    HESITATION = 256  # the performer hesitated (known to a generator or set by a curator)
    PROPOSED = 512  # found by an automatic segmenter (``touche mocap-to-stream --segment auto``):
    #                 a curator has not checked its bounds and class yet


class FrameFlag(enum.IntFlag):
    """Bits of the optional per-frame ``frame_flags`` dataset."""

    LATE = 1  # the sampler took this frame more than half a period late
    DROPPED = 2  # no sample for this tick: the previous one is repeated
    DEVICE_LOST = 4  # the device was disconnected


def class_index(name_or_index: str | int) -> int:
    """Class index from a name (``"up_left"``) or an index; raises ``ValueError``."""
    if isinstance(name_or_index, (int, np.integer)):
        if 0 <= int(name_or_index) < N_CLASSES:
            return int(name_or_index)
        raise ValueError(f"class index {name_or_index} is not in 0..{N_CLASSES - 1}")
    try:
        return CLASSES.index(str(name_or_index))
    except ValueError:
        raise ValueError(f"unknown class {name_or_index!r}; classes are {', '.join(CLASSES)}") from None
