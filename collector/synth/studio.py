"""The synthetic studio on disk: what ``touche synth-mocap --out DIR`` writes.

``DIR/``
  ``takes/<clip>.c3d``   one Vicon-like take per clip: the marker set (``markerset.py``) on the
                         body and both blades at ``rate`` Hz, millimetres, Z up, the actor placed
                         and turned somewhere in the room, with the faults of ``faults.py``
  ``takes/<clip>.bvh``   the skeleton of the same clip (hips as the BVH root, centimetres, Y up)
  ``ground_truth.h5``    the clips as generated (schema-v1 mocap file, 30 fps, character space)
  ``faults.json``        per take: the placement, and every injected gap, spike and swap
  ``mapping.json``       the marker set's mapping (``collector.mocap.mapping`` format)
  ``mapping_bvh.json``   the mapping of the BVH takes
  ``clean.json``         a cleaning config naming the marker set's rigid clusters (optional:
                         cleaning finds them from rigid distances without it)
  ``manifest.json``      the takes with their kind, direction and name, for ``import-mocap``
  ``studio.json``        what was made: seed, minutes, rate, counts

The true marker trajectories are not stored: :func:`true_markers` recomputes them exactly from
``ground_truth.h5`` and ``faults.json`` (deterministic), which is what the benchmark scores
cleaning against.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from collector.mocap.bvh import write_bvh
from collector.mocap.c3d import write_c3d
from collector.mocap.clean import resample_clip
from collector.mocap.markers import Markers
from collector.synth.faults import FaultConfig, inject
from collector.synth.fighter import generate_clips
from collector.synth.markerset import bvh_mapping_dict, clusters, mapping_dict, marker_set, markers_of_clip
from touche.data import Dataset, MocapClip
from touche.skeleton import Skeleton

DEFAULT_RATE = 100.0
Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # Y-up (x, y, z) -> Z-up (x, -z, y)


def placement(rng: np.random.Generator) -> dict[str, Any]:
    """Where the actor stands in the room for a take: a turn about the vertical and a shift."""
    return {
        "yaw_rad": float(rng.uniform(-np.pi, np.pi)),
        "offset_m": [float(rng.uniform(-1.5, 1.5)), 0.0, float(rng.uniform(-1.5, 1.5))],
    }


def to_room(P: np.ndarray, place: dict[str, Any]) -> np.ndarray:
    """Character-space metres (Y up) -> the room as Vicon records it (millimetres, Z up)."""
    r = Rotation.from_rotvec([0.0, place["yaw_rad"], 0.0])
    world = r.apply(P.reshape(-1, 3)).reshape(P.shape) + np.array(place["offset_m"])
    return (world @ Z_UP.T) * 1000.0


def true_markers(clip: MocapClip, skeleton: Skeleton, rate: float, place: dict[str, Any] | None = None) -> np.ndarray:
    """(T, M, 3) fault-free markers of a clip at ``rate``: metres, character space; in the room
    (millimetres, Z up) when ``place`` is given. The pose is resampled first (positions by
    cubic splines, rotations by slerp), so markers stay rigid on their segments."""
    P = markers_of_clip(resample_clip(clip, rate), skeleton)
    return to_room(P, place) if place is not None else P


def _bvh(path: Path, clip: MocapClip, skeleton: Skeleton) -> None:
    """The clip's skeleton as BVH: hips as the root with position channels, centimetres."""
    joints = skeleton.joints[1:]
    parents = [p - 1 for p in skeleton.parents[1:]]
    R = Rotation.from_quat(clip.joint_rot.reshape(-1, 4).astype(np.float64))
    T, J = clip.joint_rot.shape[:2]
    Rm = R.as_matrix().reshape(T, J, 3, 3)
    local = np.empty((T, J - 1, 4))
    for k, j in enumerate(range(1, J)):
        p = skeleton.parents[j]
        Rl = Rm[:, j] if p == 0 else np.einsum("tji,tjk->tik", Rm[:, p], Rm[:, j])
        local[:, k] = Rotation.from_matrix(Rl).as_quat()
    offsets = skeleton.offsets[1:].astype(np.float64) * 100.0
    ends = {
        joints.index(n): np.array([0.0, 0.0, 0.0])
        for n in ("head_end", "left_toe", "right_toe", "left_hand", "right_hand")
    }
    write_bvh(
        path,
        joints,
        parents,
        offsets,
        local,
        clip.joint_pos[:, 1].astype(np.float64) * 100.0,
        1.0 / clip.fps,
        end_sites=ends,
    )


def write_studio(
    out: str | Path,
    minutes: float = 15.0,
    seed: int = 0,
    rate: float = DEFAULT_RATE,
    faults: FaultConfig | None = None,
    progress: Callable[[str], None] | None = None,
    bvh: bool = True,
) -> dict[str, Any]:
    """Write the synthetic studio into ``out`` (see the module docstring). Returns ``studio.json``."""
    t_start = time.perf_counter()
    out = Path(out)
    takes_dir = out / "takes"
    takes_dir.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda _msg: None)
    skeleton, clips = generate_clips(minutes, seed)
    say(
        f"generated {len(clips)} clips ({sum(c.duration for c in clips) / 60:.1f} min) in {time.perf_counter() - t_start:.1f} s"
    )

    with Dataset.create(out / "ground_truth.h5", "mocap", writer="touche synth-mocap", overwrite=True) as ds:
        ds.write_skeleton(skeleton)
        for c in clips:
            ds.write_clip(c)
        ds.make_splits(seed=seed)

    markers = marker_set()
    labels = tuple(m.full_label for m in markers)
    rng = np.random.default_rng([seed, 4])
    record: dict[str, Any] = {"marker_set": [m.full_label for m in markers], "takes": {}}
    manifest: dict[str, Any] = {"mapping": "mapping.json", "fps": 30, "takes": []}
    n_faults = {"gaps": 0, "spikes": 0, "swaps": 0}
    for i, c in enumerate(clips):
        place = placement(rng)
        P_true = true_markers(c, skeleton, rate, place) / 1000.0  # metres, Z up, in the room
        P, rec = inject(P_true, markers, rate, rng, faults)
        rec["placement"] = place
        record["takes"][c.name] = rec
        for k in n_faults:
            n_faults[k] += len(rec[k])
        res = np.where(np.isnan(P).any(axis=2), -1.0, 0.8)
        m = Markers(
            positions=P * 1000.0, labels=labels, rate=rate, units="mm", residuals=res, first_frame=1, source=c.name
        )
        write_c3d(m, takes_dir / f"{c.name}.c3d")
        if bvh:
            _bvh(takes_dir / f"{c.name}.bvh", c, skeleton)
        take = {"file": f"takes/{c.name}.c3d", "kind": c.kind, "direction": c.direction, "name": c.name}
        manifest["takes"].append(take)
        if (i + 1) % 10 == 0 or i + 1 == len(clips):
            say(f"wrote {i + 1}/{len(clips)} takes")

    (out / "faults.json").write_text(json.dumps(record))
    (out / "mapping.json").write_text(json.dumps(mapping_dict(), indent=1))
    (out / "mapping_bvh.json").write_text(json.dumps(bvh_mapping_dict(), indent=1))
    (out / "clean.json").write_text(json.dumps({"clusters": clusters()}, indent=1))
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1))
    kinds: dict[str, float] = {}
    for c in clips:
        kinds[c.kind] = kinds.get(c.kind, 0.0) + c.duration
    info = {
        "seed": seed,
        "minutes_requested": minutes,
        "seconds": round(sum(c.duration for c in clips), 3),
        "seconds_by_kind": {k: round(v, 3) for k, v in kinds.items()},
        "clips": len(clips),
        "rate_hz": rate,
        "markers": len(markers),
        "faults": n_faults,
        "fault_config": (faults or FaultConfig()).to_dict(),
        "bvh": bvh,
        "write_s": round(time.perf_counter() - t_start, 2),
    }
    (out / "studio.json").write_text(json.dumps(info, indent=1))
    return info
