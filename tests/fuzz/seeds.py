"""Valid seed files for the fuzz suite, built in code (no fuzzed or seed file is committed).

Each builder writes one small valid file (or run folder) of its reader into a folder and
returns its path; :func:`build_seeds` makes them all once. The seeds are small on purpose:
a mutated case must be cheap to read, and every size a mutation can claim is bounded by the
few kilobytes really there.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from touche.data import CLASSES, Dataset, GestureStream, LiveStreamWriter, MocapClip
from touche.features import defence as DF
from touche.features.gesture import N_FEATURES, FeatureSpec
from touche.runtime.bundle import save_model
from touche.runtime.recognizer import EventConfig
from touche.skeleton import default_skeleton


def _poses(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 90.0
    head = np.zeros((n, 7))
    head[:, :3] = [0.0, 1.7, 0.0]
    head[:, 3:] = Rotation.from_euler("y", 0.1 * np.sin(t)[:, None]).as_quat()
    left, right = head.copy(), head.copy()
    left[:, :3] += [-0.1, -0.5, -0.3]
    right[:, :3] += [0.1, -0.4, -0.3] + 0.05 * rng.standard_normal(3)
    right[:, 3:] = Rotation.from_euler("x", 0.5 * np.sin(2 * t)[:, None]).as_quat()
    return head, left, right


def _stream(name: str, n: int, segments, seed: int, **kw) -> GestureStream:
    head, left, right = _poses(n, seed)
    return GestureStream.from_segments(name, np.arange(n) / 90.0, head, left, right, segments, subject="s01",
                                       source="fuzz", frame_flags=np.zeros(n, np.uint8), **kw)


def gestures_h5(folder: Path) -> Path:
    path = folder / "gestures.h5"
    with Dataset.create(path, "gestures") as ds:
        ds.write_stream(_stream("s0", 60, [(5, 25, 3), (30, 50, 6, 5, 16)], 0))
        edited = _stream("s1", 40, [(4, 20, 2)], 1, handedness="left")
        progress = edited.progress.copy()
        progress[4:20] = np.sqrt(np.linspace(0.0, 1.0, 16))
        ds.write_stream(edited.replace(progress=progress, attrs={"progress_edited": True, "flags": ["checked"]}))
        ds.set_split("train", ["s0"])
        ds.set_split("test", ["s1"])
    return path


def live_h5(folder: Path) -> Path:
    """A recording as the live writer leaves it (SWMR, latest file format)."""
    path = folder / "live.h5"
    head, left, right = _poses(50, 2)
    with LiveStreamWriter(path, "take", subject="s02", flush_interval=0.0) as w:
        for i in range(50):
            held = 10 <= i < 30
            w.append(i / 90, head[i], left[i], right[i], [1, 1, 1], held, label=4 if held else 0)
        w.add_segment(10, 30, 4)
    return path


def mocap_h5(folder: Path) -> Path:
    path = folder / "mocap.h5"
    sk = default_skeleton()
    with Dataset.create(path, "mocap") as ds:
        ds.write_skeleton(sk)
        for i, (kind, direction) in enumerate((("attack", 3), ("defence", 0))):
            n = 12
            pos = np.repeat(sk.rest_positions()[None], n, axis=0) + np.linspace(0, 0.1, n)[:, None, None]
            rot = np.tile([0.0, 0.0, 0.0, 1.0], (n, sk.n_joints, 1))
            sword = np.tile([[0.3, 1.8, 0.4], [0.0, 1.1, 0.2]], (n, 1, 1))
            opp = np.tile([[0.0, 1.5, 0.6], [0.2, 1.2, 1.5]], (n, 1, 1))
            ds.write_clip(MocapClip(f"c{i}", np.arange(n) / 30.0, pos, rot, sword, opp, kind=kind, direction=direction,
                                    source="fuzz", cleaning={"summary": {"filled": 2}}))
        ds.set_split("train", ["c0"])
    return path


BVH = """HIERARCHY
ROOT Hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Spine
\t{
\t\tOFFSET 0 10 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tJOINT Head
\t\t{
\t\t\tOFFSET 0 8 1
\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\t\tEnd Site
\t\t\t{
\t\t\t\tOFFSET 0 4 0
\t\t\t}
\t\t}
\t}
\tJOINT Arm
\t{
\t\tOFFSET 5 9 0
\t\tCHANNELS 3 Xrotation Yrotation Zrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 6 0 0
\t\t}
\t}
}
MOTION
Frames: 8
Frame Time: 0.0333333
"""


def bvh(folder: Path) -> Path:
    rng = np.random.default_rng(3)
    rows = np.round(rng.uniform(-40, 40, (8, 15)), 3)
    path = folder / "take.bvh"
    path.write_text(BVH + "\n".join(" ".join(f"{v:g}" for v in r) for r in rows) + "\n", encoding="utf-8")
    return path


def nexus_csv(folder: Path) -> Path:
    rng = np.random.default_rng(4)
    lines = ["Model Outputs", "100", ",,S:LKneeAngles,,", "Frame,Sub Frame,X,Y,Z", ",,deg,deg,deg"]
    lines += [f"{f},0,{f * 1.5:g},{-f:g},{f / 3:.4g}" for f in range(3, 9)]
    lines += ["", "Trajectories", "100", ",,S:A,,,S:B,,,S:C,,", "Frame,Sub Frame" + ",X,Y,Z" * 3, ",," + ",".join(["mm"] * 9)]
    for f in range(3, 15):
        cells = [f"{v:.3f}" for v in rng.uniform(-900, 900, 9)]
        if f in (6, 7):
            cells[3:6] = ["", "", ""]  # a gap
        lines.append(f"{f},0," + ",".join(cells))
    path = folder / "trial.csv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def c3d(folder: Path) -> Path:
    from collector.mocap.c3d import write_c3d
    from collector.mocap.markers import Markers

    rng = np.random.default_rng(5)
    pos = rng.uniform(-1000, 1000, (20, 4, 3))
    pos[5:8, 1] = np.nan
    markers = Markers(pos, ("S:A", "S:B", "S:C", "S:D"), 100.0, units="mm", first_frame=1,
                      model_outputs={"S:Angle": rng.uniform(-90, 90, (20, 3))}, model_output_types={"S:Angle": "angles"})
    path = folder / "trial.c3d"
    write_c3d(markers, path)
    return path


def gesture_tensors(seed: int, channels: int, dilations, kernel: int, progress_dilations=(),
                    progress_channels: int = 0) -> dict[str, np.ndarray]:
    """Random weights of the gesture network, as the trainer's state dict names them; with
    ``progress_dilations``, the progress head's own stack (``pconvs``) too."""
    rng = np.random.default_rng(seed)
    t: dict[str, np.ndarray] = {}
    for prefix, c, ds in (("convs", channels, dilations), ("pconvs", progress_channels, progress_dilations)):
        c_in = N_FEATURES
        for i, _ in enumerate(ds):
            t[f"{prefix}.{i}.weight"] = rng.normal(0, 0.4, (c, c_in, kernel)).astype(np.float32)
            t[f"{prefix}.{i}.bias"] = rng.normal(0, 0.1, c).astype(np.float32)
            c_in = c
    t["class_head.weight"] = rng.normal(0, 0.4, (len(CLASSES), channels)).astype(np.float32)
    t["class_head.bias"] = rng.normal(0, 0.1, len(CLASSES)).astype(np.float32)
    t["progress_head.weight"] = rng.normal(0, 0.4, (1, progress_channels if progress_dilations else channels)).astype(np.float32)
    t["progress_head.bias"] = np.zeros(1, np.float32)
    return t


def gesture_bundle(folder: Path) -> Path:
    run = folder / "gesture_run"
    channels, kernel, dilations = 6, 3, [2, 1]
    t = gesture_tensors(6, channels, dilations, kernel)
    t["feature_mean"] = np.zeros(N_FEATURES, np.float32)
    t["feature_std"] = np.ones(N_FEATURES, np.float32)
    meta = {
        "model": "gesture-conv1d",
        "architecture": {"in_features": N_FEATURES, "channels": channels, "kernel_size": kernel, "dilations": dilations,
                         "n_classes": len(CLASSES), "receptive_field": 1 + sum((kernel - 1) * d for d in dilations)},
        "classes": list(CLASSES),
        "fps": 90.0,
        "features": FeatureSpec().to_dict(),
        "normalization": {"mean": [0.1] * N_FEATURES, "std": [1.5] * N_FEATURES},
        "events": asdict(EventConfig()),
        "config": {},
    }
    save_model(run, "gesture", t, meta)
    return run


def defence_bundle(folder: Path) -> Path:
    run = folder / "defence_run"
    sk = default_skeleton()
    j = sk.n_joints
    rng = np.random.default_rng(7)
    grid, dims = [2, 2, 1], [DF.n_inputs(j), 8, DF.n_outputs(j)]
    k = int(np.prod(grid))
    t = {}
    for i in range(2):
        t[f"W{i}"] = (rng.standard_normal((k, dims[i], dims[i + 1])) / np.sqrt(dims[i])).astype(np.float32)
        t[f"b{i}"] = (0.1 * rng.standard_normal((k, dims[i + 1]))).astype(np.float32)
    t["x_mean"], t["x_std"] = np.zeros(dims[0], np.float32), np.ones(dims[0], np.float32)
    t["y_mean"], t["y_std"] = np.zeros(dims[2], np.float32), np.full(dims[2], 0.01, np.float32)
    t["y_lo"], t["y_hi"] = np.full(dims[2], -5.0, np.float32), np.full(dims[2], 5.0, np.float32)
    meta = {
        "model": "defence-grid-mlp", "features_version": DF.FEATURES_VERSION, "n_joints": j, "blade_length_m": 0.9,
        "residual": True, "fps": 30.0, "history": list(DF.HISTORY), "layers": dims, "n_layers": 2,
        "n_inputs": dims[0], "n_outputs": dims[-1],
        "grid": {"shape": grid, "lo": [-0.6, 0.2, 0.3], "size": [1.2, 2.0, 0.7]},
        "skeleton": {"joints": list(sk.joints), "parents": list(sk.parents), "offsets": sk.offsets.tolist()},
    }
    save_model(run, "defence", t, meta)
    return run


BUILDERS = {
    "gestures_h5": (gestures_h5, live_h5),
    "mocap_h5": (mocap_h5,),
    "bvh": (bvh,),
    "nexus_csv": (nexus_csv,),
    "c3d": (c3d,),
    "bundle": (gesture_bundle, defence_bundle),
}


def build_seeds(folder: Path) -> dict[str, list[Path]]:
    """Every seed, by reader, made read-only: a mutation that writes into a seed fails loudly."""
    folder.mkdir(parents=True, exist_ok=True)
    seeds = {reader: [b(folder) for b in builders] for reader, builders in BUILDERS.items()}
    for path in folder.rglob("*"):
        if path.is_file():
            path.chmod(0o444)
    return seeds
