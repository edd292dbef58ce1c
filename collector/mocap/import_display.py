"""``TakeDisplay``: what the Import page draws of one imported take (Qt-free).

- **One frame for everything in the 3D view.** A mapped clip is in *character space*: the
  mapping moved the world so that the root of its first frame is the origin and faces +Z
  (``mapping.info["origin_m"]`` and ``["start_heading_rad"]``: world -> character is
  ``(p - origin) @ Ry(heading)``). The markers are moved by the same rigid motion, so they sit
  on the skeleton they were mapped to. A take cleaned without a mapping is shown in the
  cleaned world (metres, Y up).
- **One clock.** A view frame is a frame of the clip (or of the cleaned markers, at the
  target rate); a marker is drawn from the source sample nearest in time. Where the marker
  was recorded there, the recorded position is drawn; where it was missing and the cleaning
  filled the gap, the filled position, coloured by the gap's method; where the gap stayed
  open, nothing.
- **Gaps** come from the report's per-marker ``gap_fills`` (source rows after any crop).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from collector.mocap.clean import FILL_METHODS, up_to_y
from collector.mocap.markers import UNIT_SCALE_TO_M, Markers

RECORDED = 1  # state codes of a marker at a frame: 0 missing, 1 recorded, 2 + k filled by FILL_METHODS[k]
OPEN = -1  # a gap the cleaning left open (in ``fill_codes``)


def state_of(method: str | None) -> int:
    return OPEN if method is None else 2 + FILL_METHODS.index(method)


def world_to_character(mapping_info: dict) -> tuple[np.ndarray, np.ndarray] | None:
    """(origin (3,), R (3, 3)) with character = (world - origin) @ R, or None when unknown."""
    if not mapping_info or "origin_m" not in mapping_info or "start_heading_rad" not in mapping_info:
        return None
    yaw = float(mapping_info["start_heading_rad"])
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # about +Y by yaw
    return np.asarray(mapping_info["origin_m"], dtype=np.float64), R


def crop_offset(raw: Markers, start: float | None) -> int:
    """Rows of the raw file before the first cleaned row (``importer.crop_markers``)."""
    if not start:
        return 0
    return int(np.searchsorted(raw.time(), start, side="left"))


@dataclass
class TakeDisplay:
    raw: Markers
    cleaned: Markers
    report: dict
    offset: int = 0  # raw rows before the cleaned take's first row (a crop)
    view_rate: float = 0.0  # frames per second of the view's frames (the clip's, else the cleaned rate)

    def __post_init__(self) -> None:
        rep = self.report
        self.view_rate = self.view_rate or self.cleaned.rate
        self.up = up_to_y(rep.get("units", {}).get("up_axis", "Z"))
        units = rep.get("units", {}).get("from") or self.raw.units
        self.scale = UNIT_SCALE_TO_M[units]
        renamed = rep.get("labels", {}).get("renamed", {})
        clean_index = {lab: j for j, lab in enumerate(self.cleaned.labels)}
        # raw marker i -> its cleaned column (-1: dropped, e.g. Vicon's unlabelled *N)
        self.column = np.array([clean_index.get(renamed.get(lab, lab), -1) for lab in self.raw.labels])
        self.to_view = world_to_character(rep.get("mapping", {}))
        self.mapped = "mapping" in rep
        self.fill_codes = self._fill_codes()

    @property
    def consistent(self) -> bool:
        """Markers and skeleton can share the view (False: a mapped clip without its origin)."""
        return not self.mapped or self.to_view is not None

    @property
    def space(self) -> str:
        return "character space of the mapped clip" if self.mapped else "cleaned world (metres, Y up)"

    def _fill_codes(self) -> np.ndarray:
        """(T_clean_in, M_clean) int8: the state code of every gap sample (0 where recorded)."""
        T = int(self.report.get("summary", {}).get("frames", self.raw.n_frames - self.offset))
        codes = np.zeros((T, self.cleaned.n_markers), np.int8)
        per = self.report.get("markers", {})
        for j, lab in enumerate(self.cleaned.labels):
            for g in per.get(lab, {}).get("gap_fills", []):
                codes[g["start"] : g["stop"], j] = state_of(g.get("method"))
        return codes

    def methods(self) -> list[str]:
        """The fill methods that filled some gap of this take, in order of preference."""
        used = set(np.unique(self.fill_codes).tolist())
        return [m for k, m in enumerate(FILL_METHODS) if 2 + k in used]

    def gaps(self, label: str) -> list[tuple[float, float, str | None]]:
        """(t0, t1, method or None) of every gap of raw marker ``label``, on the raw time axis."""
        j = self.column[self.raw.labels.index(label)]
        if j < 0:
            return []
        per = self.report.get("markers", {}).get(self.cleaned.labels[j], {})
        r = self.raw.rate
        return [((g["start"] + self.offset - 0.5) / r, (g["stop"] + self.offset - 0.5) / r, g.get("method"))
                for g in per.get("gap_fills", [])]

    def fill_summary(self, label: str) -> dict[str, int]:
        """Frames per fill method (and ``"open"``) of raw marker ``label``."""
        out: dict[str, int] = {}
        for t0, t1, method in self.gaps(label):
            key = method or "open"
            out[key] = out.get(key, 0) + int(round((t1 - t0) * self.raw.rate))
        return out

    def _view(self, p: np.ndarray) -> np.ndarray:
        if self.to_view is None:
            return p
        origin, R = self.to_view
        return (p - origin) @ R

    def markers_at(self, frame: int) -> tuple[np.ndarray, np.ndarray]:
        """(points (M, 3) in the view's frame, NaN where nothing is drawn; states (M,)) of the raw
        markers at view frame ``frame`` (see the module docstring)."""
        t = frame / self.view_rate
        n_in = self.fill_codes.shape[0]
        r = int(np.clip(round(t * self.raw.rate), 0, n_in - 1)) if n_in else 0
        c = int(np.clip(round(t * self.cleaned.rate), 0, self.cleaned.n_frames - 1))
        raw = self.raw.positions[min(r + self.offset, self.raw.n_frames - 1)] * self.scale @ self.up.T
        recorded = np.isfinite(raw).all(axis=1)
        if self.raw.residuals is not None:
            recorded &= self.raw.residuals[min(r + self.offset, self.raw.n_frames - 1)] >= 0
        points = np.full((self.raw.n_markers, 3), np.nan)
        states = np.zeros(self.raw.n_markers, np.int8)
        points[recorded] = raw[recorded]
        states[recorded] = RECORDED
        col = self.column
        filled = ~recorded & (col >= 0)
        if n_in and filled.any():
            code = self.fill_codes[r, col[filled]]
            cpos = self.cleaned.positions[c, col[filled]]
            ok = (code >= 2) & np.isfinite(cpos).all(axis=1)
            idx = np.flatnonzero(filled)[ok]
            points[idx] = cpos[ok]
            states[idx] = code[ok]
        return self._view(points), states

    def center(self) -> np.ndarray:
        """(3,) the middle of the cleaned markers over the take, in the view's frame."""
        p = self.cleaned.positions[:: max(1, self.cleaned.n_frames // 200)].reshape(-1, 3)
        p = p[np.isfinite(p).all(axis=1)]
        return self._view(np.median(p, axis=0)) if len(p) else np.zeros(3)
