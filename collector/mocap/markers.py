"""``Markers``: optical marker trajectories, array-first, as every reader returns them.

``positions`` (T, M, 3) float64 in ``units`` with NaN where a sample is missing (a gap);
``residuals`` (T, M) float64 (negative where missing, 0 for interpolated/modelled points, as C3D
defines it). ``labels`` are the M marker names as stored; ``subjects`` the subject prefix of
each label (``"Daphnee"`` for ``"Daphnee:LASI"``, ``""`` when none). ``model_outputs`` holds Vicon
model outputs (angles, forces, moments, powers, ...) stored as points, kept apart from markers:
name -> (T, 3) array, with ``model_output_types`` name -> type (``"angles"``, ``"forces"``, ...).
``first_frame`` is the file's frame number of row 0 (1-based for Vicon).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

UNIT_SCALE_TO_M = {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "dm": 1e-1}


@dataclass(frozen=True, eq=False)
class Markers:
    positions: np.ndarray
    labels: tuple[str, ...]
    rate: float
    units: str = "mm"
    residuals: np.ndarray | None = None
    subjects: tuple[str, ...] | None = None
    first_frame: int = 1
    model_outputs: dict[str, np.ndarray] = field(default_factory=dict)
    model_output_types: dict[str, str] = field(default_factory=dict)
    source: str = ""
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        pos = np.array(self.positions, dtype=np.float64)
        if pos.ndim != 3 or pos.shape[2] != 3:
            raise ValueError(f"marker positions must be (T, M, 3), not {pos.shape}")
        set_(self, "positions", pos)
        labels = tuple(str(x) for x in self.labels)
        if len(labels) != pos.shape[1]:
            raise ValueError(f"{len(labels)} labels for {pos.shape[1]} markers")
        set_(self, "labels", labels)
        if self.residuals is None:
            res = np.where(np.isnan(pos).any(axis=2), -1.0, 0.0)
        else:
            res = np.array(self.residuals, dtype=np.float64)
            if res.shape != pos.shape[:2]:
                raise ValueError(f"residuals must be (T, M) = {pos.shape[:2]}, not {res.shape}")
        set_(self, "residuals", res)
        if self.subjects is None:
            subjects = tuple(lab.split(":", 1)[0] if ":" in lab else "" for lab in labels)
        else:
            subjects = tuple(str(s) for s in self.subjects)
        if len(subjects) != len(labels):
            raise ValueError("one subject per label")
        set_(self, "subjects", subjects)
        if self.units not in UNIT_SCALE_TO_M:
            raise ValueError(f"unknown units {self.units!r}; expected one of {', '.join(UNIT_SCALE_TO_M)}")
        if not self.rate > 0:
            raise ValueError(f"rate must be positive, not {self.rate}")
        set_(self, "rate", float(self.rate))
        set_(self, "model_outputs", {k: np.array(v, dtype=np.float64) for k, v in self.model_outputs.items()})
        set_(self, "model_output_types", dict(self.model_output_types))
        set_(self, "meta", dict(self.meta))

    def replace(self, **changes: Any) -> Markers:
        return dataclasses.replace(self, **changes)

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n_markers(self) -> int:
        return int(self.positions.shape[1])

    @property
    def missing(self) -> np.ndarray:
        """(T, M) bool: True where a sample is missing."""
        return np.isnan(self.positions).any(axis=2)

    @property
    def short_labels(self) -> tuple[str, ...]:
        """Labels without their subject prefix."""
        return tuple(lab.split(":", 1)[1] if ":" in lab else lab for lab in self.labels)

    def index(self, label: str) -> int:
        """Index of a marker by full or short label."""
        if label in self.labels:
            return self.labels.index(label)
        short = self.short_labels
        if label in short:
            return short.index(label)
        raise KeyError(f"no marker {label!r}")

    def in_metres(self) -> Markers:
        scale = UNIT_SCALE_TO_M[self.units]
        if scale == 1.0:
            return self
        return self.replace(positions=self.positions * scale, units="m")

    def time(self) -> np.ndarray:
        return np.arange(self.n_frames, dtype=np.float64) / self.rate
