"""What a ``train all`` run is asked to do: its data, preset, augmentation, seed and device.

A run folder remembers its settings (``run.json``); the same command on the same folder
resumes, and other settings are refused with the keys that differ (``--restart`` starts
over). The device, the CPU threads and the number of processes may change between a run and
its resumption: they change how fast a step is computed, not what it computes.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from touche import ToucheError

PRESETS = ("quick", "paper", "smoke")
DEVICES = ("cpu", "cuda")
# may differ between a run and its resumption (see the module doc)
RESUMABLE = ("device", "threads", "parallel")


@dataclass(frozen=True)
class Settings:
    gestures: str  # a gestures .h5 (originals, or a file that already holds augmented copies)
    mocap: str  # a mocap .h5 with defence clips
    preset: str = "quick"
    augment: int = 6  # perturbed copies per stream; 0: none
    seed: int = 0
    device: str = "cpu"
    threads: int | None = None  # torch / BLAS threads of each training process (None: 1 on a CPU)
    parallel: bool | None = None  # train both models at once in two processes (None: when it pays)

    def __post_init__(self) -> None:
        if self.preset not in PRESETS:
            raise ToucheError(f"--preset must be one of {', '.join(PRESETS)}, not {self.preset!r}")
        if self.device not in DEVICES:
            raise ToucheError(f"--device must be {' or '.join(DEVICES)}, not {self.device!r}")
        if not isinstance(self.augment, int) or self.augment < 0:
            raise ToucheError(f"--augment must be 0 or more, not {self.augment!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ToucheError(f"--seed must be 0 or more, not {self.seed!r}")
        if self.threads is not None and (not isinstance(self.threads, int) or self.threads < 1):
            raise ToucheError(f"--threads must be 1 or more, not {self.threads!r}")
        for name in ("gestures", "mocap"):
            if not Path(getattr(self, name)).is_file():
                raise ToucheError(f"{getattr(self, name)}: no such file (--{name})")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Settings:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ToucheError(f"unknown train-all settings: {', '.join(unknown)}")
        return cls(**d)

    def lane_threads(self) -> int:
        return self.threads or 1

    def runs_parallel(self, world: int = 1) -> bool:
        """Both models at once, one process each: on a CPU with two cores or more, one process."""
        if self.parallel is not None:
            return bool(self.parallel) and world == 1
        return self.device == "cpu" and world == 1 and (os.cpu_count() or 1) >= 2
