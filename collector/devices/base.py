"""The one small protocol every device backend follows.

A backend yields timestamped :class:`Sample` objects: head, left and right poses (3, 7),
tracking flags (3,) and the gesture button. The recorder owns the backend and passes it in;
widgets never import a backend. Like pyusb's ``usb.backend`` modules, each backend module
offers ``get_backend()`` that returns ``None`` (and keeps the reason) when its SDK or device is
missing, so a missing SDK is never an import error at start-up.

Protocol (duck-typed, see :class:`Device`):

- ``open()`` acquires the device; raises :class:`DeviceUnavailable` with the reason.
- ``read(t) -> Sample | None``: the newest state at sampler time ``t`` (seconds on the
  sampler's monotonic clock); ``None`` when nothing new arrived since the last read (the
  recorder repeats the previous pose and flags the frame DROPPED); raises :class:`DeviceLost`
  when the device disconnected.
- ``close()`` releases it.

Optional hooks: ``read_many(ts) -> list[Sample]`` (fast path for generation at full speed),
``prompt(label, t)`` (a simulated player "sees" the prompt; real devices ignore it) and
``annotate(t_start, t_stop) -> (label, flags) | None`` (a generator's ground truth for a take:
which direction it really struck and whether it hesitated).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from touche import ToucheError

IDENTITY_POSE = np.array([0, 0, 0, 0, 0, 0, 1], dtype=np.float64)


class DeviceUnavailable(ToucheError):
    """A backend cannot be used here: its SDK or device is missing (the message says which)."""


class DeviceLost(ToucheError):
    """The device disconnected while recording."""


@dataclass
class Sample:
    """One reading of head, left and right controller and the gesture button."""

    t: float  # sampler clock (s) at which this state was valid
    poses: np.ndarray  # (3, 7) head, left, right: x y z qx qy qz qw
    tracked: np.ndarray = field(default_factory=lambda: np.ones(3, dtype=bool))  # (3,)
    button: bool = False

    def __post_init__(self) -> None:
        self.poses = np.asarray(self.poses, dtype=np.float64).reshape(3, 7)
        self.tracked = np.asarray(self.tracked, dtype=bool).reshape(3)
        self.button = bool(self.button)


@runtime_checkable
class Device(Protocol):
    name: str

    def open(self) -> None: ...

    def read(self, t: float) -> Sample | None: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class BackendInfo:
    """What the device picker shows: a backend, whether it can be used, and why not."""

    name: str
    available: bool
    reason: str = ""  # empty when available
    description: str = ""
