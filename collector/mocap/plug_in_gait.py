"""Plug-in Gait joint centres from the markers and the subject's measurements.

Vicon's Plug-in Gait (the Conventional Gait Model, Davis et al. 1991, Kadaba et al. 1990, as
Vicon's "Plug-in Gait Reference Guide" describes it) places joint centres from markers and a few
measured lengths (the ``PROCESSING`` parameters Nexus stores in the C3D). In the file's units
(millimetres) and axes:

- **pelvis**: origin midway between the ASIS; y from RASI to LASI; x forward (from the sacrum,
  the PSIS midpoint, to the origin, made perpendicular to y); z = x × y (up);
- **hip** (Davis): ``C = 0.115 LegLength - 15.3``; in the pelvis frame, with the marker
  radius r = 7 mm, θ = 0.5 rad, β = 0.314 rad, a = InterAsisDistance / 2,
  ``x = (-AsisTrocanterDistance - r) cos β + C cos θ sin β``,
  ``y = ±(a - C sin θ)`` (+ left), ``z = (-AsisTrocanterDistance - r) sin β - C cos θ cos β``.
  A zero InterAsisDistance is measured from the markers; a zero AsisTrocanterDistance comes
  from Vicon's regression ``0.1288 LegLength - 48.56``;
- **knee**, **ankle** (the "chord" function): the centre J lies in the plane of the wand marker
  (THI, TIB), the proximal centre and the lateral marker (KNE, ANK), at ``width / 2 + r`` from
  the lateral marker, with the proximal centre seen from J at a right angle to the marker;
- **shoulder**: the chord of the thorax origin (CLAV moved back by r along the thorax's x), the
  shoulder marker and a wand perpendicular to both, at ``ShoulderOffset + r``;
- **elbow**: the chord of the shoulder centre, ELB and the normal of the arm's plane (shoulder
  centre, ELB, the wrist bar's midpoint), at ``ElbowWidth / 2 + r``;
- **wrist**: the wrist bar's midpoint moved by ``WristWidth / 2 + r`` along the forearm's
  flexion axis (perpendicular to the forearm and to the bar).

``compare_with_bones`` measures them against the segment origins Plug-in Gait itself wrote
(``LFEO`` = knee, ``LTIO`` = ankle, ``LHUO`` = elbow, ``LRAO`` = wrist, ``LCLO`` = shoulder,
the femur's proximal point ``LFEP`` = hip, ...) where the file holds them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from collector.mocap.markers import Markers

MARKER_DIAMETER_MM = 14.0  # Vicon's default; a subject's VSK may say otherwise (see estimate_marker_diameter)
THETA, BETA = 0.500000178813934, 0.314000427722931  # Davis's angles, as Vicon writes them
# joint centre -> the Plug-in Gait bone point that is the same place
BONE_OF = {
    "LHJC": "LFEP", "RHJC": "RFEP", "LKJC": "LFEO", "RKJC": "RFEO", "LAJC": "LTIO", "RAJC": "RTIO",
    "LSJC": "LCLO", "RSJC": "RCLO", "LEJC": "LHUO", "REJC": "RHUO", "LWJC": "LRAO", "RWJC": "RRAO",
}


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def chord(wand: np.ndarray, proximal: np.ndarray, lateral: np.ndarray, delta: float) -> np.ndarray:
    """(T, 3) joint centre J in the plane of the three points, ``delta`` from ``lateral``, with
    ``proximal`` seen from J at a right angle to ``lateral`` (so J lies on the circle whose
    diameter joins them), on the far side of that diameter from the wand."""
    v = proximal - lateral
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    u = v / length
    n = _unit(np.cross(wand - lateral, v))  # normal of the plane
    side = np.cross(n, u)  # in the plane, perpendicular to the diameter, away from the wand
    cos = np.clip(delta / length, -1.0, 1.0)
    return lateral + delta * (cos * u + np.sqrt(1.0 - cos**2) * side)


def measurements(markers: Markers) -> dict[str, float]:
    """The subject's measurements in mm, with Plug-in Gait's rules for the zero (automatic) ones."""
    p = {k.upper(): float(v) for k, v in markers.meta.get("processing", {}).items()}
    need = ["LLEGLENGTH", "RLEGLENGTH", "LKNEEWIDTH", "RKNEEWIDTH", "LANKLEWIDTH", "RANKLEWIDTH"]
    missing = [k for k in need if not p.get(k)]
    if missing:
        raise ValueError(f"Plug-in Gait needs the subject's {', '.join(missing)} (PROCESSING parameters)")
    if not p.get("INTERASISDISTANCE"):
        lasi, rasi = (markers.positions[:, markers.index(n)] for n in ("LASI", "RASI"))
        p["INTERASISDISTANCE"] = float(np.nanmean(np.linalg.norm(lasi - rasi, axis=-1)))
    for side in "LR":
        if not p.get(f"{side}ASISTROCANTERDISTANCE"):
            p[f"{side}ASISTROCANTERDISTANCE"] = 0.1288 * p[f"{side}LEGLENGTH"] - 48.56
    return p


def joint_centres(
    markers: Markers, subject: dict[str, float] | None = None, marker_diameter_mm: float = MARKER_DIAMETER_MM
) -> dict[str, np.ndarray]:
    """Plug-in Gait joint centres (T, 3) in the markers' own units and axes: ``LHJC``, ``RHJC``,
    ``LKJC``, ``RKJC``, ``LAJC``, ``RAJC`` and, with the upper-body markers, ``LSJC``, ``RSJC``,
    ``LEJC``, ``REJC``, ``LWJC``, ``RWJC``. ``subject``: measurements in mm (default: the
    file's, :func:`measurements`)."""
    to_mm = {"mm": 1.0, "cm": 10.0, "dm": 100.0, "m": 1000.0}[markers.units]
    mm = markers if to_mm == 1.0 else markers.replace(positions=markers.positions * to_mm, units="mm")
    s = measurements(mm) if subject is None else subject
    m = {lab: mm.positions[:, i] for i, lab in enumerate(mm.short_labels)}
    need = {"LASI", "RASI", "LPSI", "RPSI", "LTHI", "RTHI", "LKNE", "RKNE", "LTIB", "RTIB", "LANK", "RANK"}
    if not need <= set(m):
        raise ValueError(f"Plug-in Gait needs the markers {', '.join(sorted(need - set(m)))}")
    r = marker_diameter_mm / 2
    out = _lower_body(m, s, r)
    if all(k in m for k in ("CLAV", "C7", "STRN", "T10", "LSHO", "RSHO")):
        out.update(_upper_body(m, s, r))
    return {k: v / to_mm for k, v in out.items()}


def _lower_body(m: dict[str, np.ndarray], s: dict[str, float], r: float) -> dict[str, np.ndarray]:
    origin = (m["LASI"] + m["RASI"]) / 2
    y = _unit(m["LASI"] - m["RASI"])
    back = origin - (m["LPSI"] + m["RPSI"]) / 2
    x = _unit(back - np.sum(back * y, axis=-1, keepdims=True) * y)
    z = np.cross(x, y)
    C = 0.115 * (s["LLEGLENGTH"] + s["RLEGLENGTH"]) / 2 - 15.3
    a = s["INTERASISDISTANCE"] / 2
    out: dict[str, np.ndarray] = {}
    for side, sign in (("L", 1.0), ("R", -1.0)):
        at = s[f"{side}ASISTROCANTERDISTANCE"]
        hx = (-at - r) * np.cos(BETA) + C * np.cos(THETA) * np.sin(BETA)
        hy = sign * (a - C * np.sin(THETA))
        hz = (-at - r) * np.sin(BETA) - C * np.cos(THETA) * np.cos(BETA)
        hjc = origin + hx * x + hy * y + hz * z
        kjc = chord(m[f"{side}THI"], hjc, m[f"{side}KNE"], s[f"{side}KNEEWIDTH"] / 2 + r)
        ajc = chord(m[f"{side}TIB"], kjc, m[f"{side}ANK"], s[f"{side}ANKLEWIDTH"] / 2 + r)
        out |= {f"{side}HJC": hjc, f"{side}KJC": kjc, f"{side}AJC": ajc}
    return out


def _upper_body(m: dict[str, np.ndarray], s: dict[str, float], r: float) -> dict[str, np.ndarray]:
    # thorax: z down (upper midpoint to lower), x forward (back midpoint to front)
    z = _unit((m["STRN"] + m["T10"]) / 2 - (m["CLAV"] + m["C7"]) / 2)
    fwd = (m["CLAV"] + m["STRN"]) / 2 - (m["T10"] + m["C7"]) / 2
    y = _unit(np.cross(z, fwd))
    x = np.cross(y, z)
    origin = m["CLAV"] - r * x
    out: dict[str, np.ndarray] = {}
    for side in "LR":
        sho = m[f"{side}SHO"]
        wand = np.cross(sho - origin, x) if side == "R" else np.cross(x, sho - origin)
        sjc = chord(origin + _unit(wand), origin, sho, s.get(f"{side}SHOULDEROFFSET", 0.0) + r)
        out[f"{side}SJC"] = sjc
        if not all(f"{side}{k}" in m for k in ("ELB", "WRA", "WRB")):
            continue
        elb = m[f"{side}ELB"]
        wri = (m[f"{side}WRA"] + m[f"{side}WRB"]) / 2
        # the same normal for both arms: the right elbow's centre lies on its other side
        sign = 1.0 if side == "L" else -1.0
        normal = elb + 500.0 * _unit(np.cross(sjc - elb, wri - elb))
        ejc = chord(normal, sjc, elb, sign * (s.get(f"{side}ELBOWWIDTH", 0.0) / 2 + r))
        flex = _unit(np.cross(ejc - wri, m[f"{side}WRA"] - m[f"{side}WRB"]))  # the forearm's flexion axis
        out[f"{side}EJC"] = ejc
        out[f"{side}WJC"] = wri - sign * (s.get(f"{side}WRISTWIDTH", 0.0) / 2 + r) * flex
    return out


def estimate_marker_diameter(markers: Markers) -> float | None:
    """The marker diameter (mm) Plug-in Gait used for this file, from its hip points (the hip
    centre moves linearly with the marker radius), or None without them."""
    if not {"LFEP", "RFEP"} <= set(markers.model_outputs):
        return None
    at0, at1 = joint_centres(markers, marker_diameter_mm=0.0), joint_centres(markers, marker_diameter_mm=2.0)
    num = den = 0.0
    for jc in ("LHJC", "RHJC"):
        step = at1[jc] - at0[jc]  # per mm of radius
        off = markers.model_outputs[BONE_OF[jc]] - at0[jc]
        ok = np.isfinite(off).all(axis=1) & np.isfinite(step).all(axis=1)
        num += float(np.sum(off[ok] * step[ok]))
        den += float(np.sum(step[ok] ** 2))
    return round(2.0 * num / den, 1) if den > 0 else None


def compare_with_bones(markers: Markers, centres: dict[str, np.ndarray] | None = None) -> dict[str, Any]:
    """Distances (in the markers' units) between our centres and the bone points Plug-in Gait
    wrote in the file: {centre: {bone, mean, max, frames}}."""
    centres = joint_centres(markers) if centres is None else centres
    out: dict[str, Any] = {}
    for jc, bone in BONE_OF.items():
        if jc not in centres or bone not in markers.model_outputs:
            continue
        d = np.linalg.norm(centres[jc] - markers.model_outputs[bone], axis=-1)
        d = d[np.isfinite(d)]
        if d.size:
            out[jc] = {"bone": bone, "mean": float(d.mean()), "max": float(d.max()), "frames": int(d.size)}
    return out


def with_joint_centres(markers: Markers, marker_diameter_mm: float = MARKER_DIAMETER_MM) -> Markers:
    """The markers plus Plug-in Gait's joint centres as virtual markers (``LHJC``, ... with the
    subject prefix of ``LASI``), so that a mapping can name them like markers."""
    centres = joint_centres(markers, marker_diameter_mm=marker_diameter_mm)
    label = markers.labels[markers.index("LASI")]
    prefix = label.split(":", 1)[0] + ":" if ":" in label else ""
    names = list(centres)
    pos = np.concatenate([markers.positions, np.stack([centres[n] for n in names], axis=1)], axis=1)
    res = np.concatenate([markers.residuals, np.where(np.isnan(pos[:, -len(names):, 0]), -1.0, 0.0)], axis=1)
    return markers.replace(
        positions=pos, residuals=res, labels=markers.labels + tuple(prefix + n for n in names),
        subjects=markers.subjects + (prefix[:-1],) * len(names),
    )
