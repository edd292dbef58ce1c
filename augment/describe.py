"""One short line per copy's ``augment`` parameters, for listings such as ``touche info``.

``describe({"speed": {"factor": 0.85, "wobble": [...]}, "height": {"offset_m": 0.02}, ...})``
gives ``speed x0.85 ±6%, scale x1.02, traj 2.4 cm, height +2.0 cm, yaw -13.5°, tilt 3.3°``.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def describe(params: dict[str, Any]) -> str:
    """A compact digest of the drawn parameters (the full record stays in the file)."""
    parts = []
    sp = params.get("speed")
    if sp:
        wob = sum(abs(w[0]) for w in sp.get("wobble", []))
        parts.append(f"speed x{sp['factor']:.2f}" + (f" ±{100 * wob:.0f}%" if wob else ""))
    if params.get("scale"):
        parts.append(f"scale x{params['scale']['factor']:.2f}")
    tr = params.get("trajectory")
    if tr and tr.get("amp_m"):
        peak = float(np.linalg.norm(np.sum(np.abs(np.asarray(tr["amp_m"], dtype=float)), axis=0)))
        parts.append(f"traj ≤{100 * peak:.1f} cm")
    if params.get("height"):
        parts.append(f"height {100 * params['height']['offset_m']:+.1f} cm")
    ori = params.get("orientation")
    if ori:
        tilt = float(np.linalg.norm(ori.get("hand_tilt_deg", [0.0, 0.0, 0.0])))
        parts.append(f"yaw {ori['yaw_deg']:+.1f}°, tilt {tilt:.1f}°")
    return ", ".join(parts) or "no perturbation"
