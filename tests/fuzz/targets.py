"""What each fuzzed reader runs on a case, and the independent checks of what it returns.

A target calls the real entry points a user reaches (``touche info``/``qa``, the Labeler's
session, the trainers' ``read_stream``/``read_clip``, ``import-mocap`` in report mode, the
runtime's model loaders and one step of each model) and then checks the result with code
written here, not the readers' own validation: a case may end in success only with valid data.
A reader's documented error (:data:`ERRORS`) ends a case cleanly; :class:`Invalid` marks data
that a reader accepted although it is not valid (a silent acceptance).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from collector.mocap.bvh import BvhError
from collector.mocap.c3d import MocapReadError
from touche.data import DatasetError
from touche.runtime.bundle import BundleError


class Invalid(Exception):
    """A reader returned data that breaks its format's rules."""


ERRORS = {"gestures_h5": DatasetError, "mocap_h5": DatasetError, "bvh": BvhError, "nexus_csv": MocapReadError,
          "c3d": MocapReadError, "bundle": BundleError}


def need(ok: bool, what: str) -> None:
    if not ok:
        raise Invalid(what)


def _unit(q: np.ndarray) -> bool:
    return bool(np.all(np.abs(np.linalg.norm(np.asarray(q, np.float64), axis=-1) - 1.0) <= 1e-3))


def _name_ok(name: str) -> bool:
    return isinstance(name, str) and 0 < len(name) <= 200 and name.isprintable() and "/" not in name and name not in (".", "..")


def _json_clean(obj) -> None:
    try:
        json.dumps(obj, allow_nan=False, default=str)
    except ValueError as e:
        raise Invalid(f"a report holds NaN or infinity ({e})") from None


# --- gestures ---------------------------------------------------------------------------------------
def _segments_ok(seg: np.ndarray, n: int) -> None:
    start, stop = seg["start"].astype(np.int64), seg["stop"].astype(np.int64)
    need(bool(np.all((start >= 0) & (stop <= n) & (start < stop))), "a segment outside the frames")
    need(bool(np.all(start[1:] >= stop[:-1])), "segments overlap or are not sorted")
    need(bool(np.all((seg["label"] >= 1) & (seg["label"] <= 8))), "a segment label outside 1..8")
    need(bool(np.all((seg["prompted"] >= 0) & (seg["prompted"] <= 8))), "a prompted class outside 0..8")


def _labels_ok(s) -> None:
    label = np.zeros(s.n_frames, np.int64)
    for seg in s.segments:
        label[int(seg["start"]):int(seg["stop"])] = int(seg["label"])
    need(np.array_equal(label, s.label.astype(np.int64)), "label does not follow the segments")
    p = s.progress.astype(np.float64)
    need(bool(np.all(np.isfinite(p))), "progress holds NaN")
    need(bool(np.all(np.abs(p[label == 0]) <= 1e-5)), "progress outside the segments")
    edited = bool(s.attrs.get("progress_edited"))
    for seg in s.segments:
        a, z = int(seg["start"]), int(seg["stop"])
        span = p[a:z]
        if not edited:
            lin = np.arange(z - a) / (z - a - 1) if z - a > 1 else np.ones(1)
            need(bool(np.allclose(span, lin, atol=1e-4)), "progress is not linear in a segment")
        else:
            need(bool(np.all((span >= -1e-5) & (span <= 1 + 1e-5))), "edited progress outside 0..1")
            need(bool(np.all(np.diff(span) >= -1e-5)), "edited progress decreases")
            need(abs(span[-1] - 1.0) <= 1e-5 and (z - a == 1 or abs(span[0]) <= 1e-5), "edited progress ends wrong")


def check_stream(s) -> None:
    n = s.n_frames
    need(_name_ok(s.name), f"stream name {s.name!r}")
    need(bool(np.all(np.isfinite(s.t))) and bool(np.all(np.diff(s.t) > 0)), "t is not finite and increasing")
    need(1.0 <= s.fps <= 1e4 and 0.5 <= s.height_m <= 3.0, f"fps {s.fps} / height {s.height_m}")
    need(s.handedness in ("right", "left"), f"handedness {s.handedness!r}")
    for pose in (s.head, s.left, s.right):
        need(pose.shape == (n, 7) and bool(np.all(np.isfinite(pose))) and _unit(pose[:, 3:]), "a pose is not finite or unit")
    need(s.tracked.shape == (n, 3) and s.button.shape == (n,), "tracked / button shapes")
    need(s.frame_flags is None or s.frame_flags.shape == (n,), "frame_flags shape")
    _segments_ok(s.segments, n)
    _labels_ok(s)


def _format_ok(summary: dict) -> None:
    from studio.commands.info import _escaped, format_summary

    text = format_summary(_escaped(summary))
    need(all(line.isprintable() for line in text.split("\n")), "touche info prints a control character")


def gestures_h5(path: Path) -> None:
    from labeler.edits import EditSession
    from labeler.qa import run_qa
    from touche.data import Dataset

    with Dataset.open(path) as ds:  # touche info
        ds.check()
        summary = ds.summary()
        need(ds.kind == "gestures", "kind")
        streams = [ds.read_stream(n) for n in ds.names()]  # the trainers, augment
        splits = ds.splits()
    _json_clean(summary)
    _format_ok(summary)
    for s in streams:
        check_stream(s)
    names = {s.name for s in streams}
    need(all(m in names for members in splits.values() for m in members), "a split names a missing stream")
    _json_clean(run_qa(path))  # touche qa
    with EditSession(path) as session:  # the Labeler's reads
        for name in session.names():
            session.state(name)
            session.read(name, "head")


# --- mocap --------------------------------------------------------------------------------------------
def check_clip(c, n_joints: int) -> None:
    need(_name_ok(c.name), f"clip name {c.name!r}")
    need(bool(np.all(np.isfinite(c.t))) and bool(np.all(np.diff(c.t) > 0)), "t is not finite and increasing")
    need(1.0 <= c.fps <= 1e4, f"fps {c.fps}")
    need(c.kind in ("defence", "attack", "walk", "idle") and 0 <= c.direction <= 8, f"kind {c.kind} / direction {c.direction}")
    need(c.n_joints == n_joints, "joints differ from the skeleton")
    for a in (c.joint_pos, c.sword, c.opponent_sword):
        need(bool(np.all(np.isfinite(a))), "positions are not finite")
    need(_unit(c.joint_rot), "joint rotations are not unit quaternions")


def mocap_h5(path: Path) -> None:
    from labeler.qa import run_qa
    from touche.data import Dataset

    with Dataset.open(path) as ds:
        ds.check()
        summary = ds.summary()
        need(ds.kind == "mocap", "kind")
        clips = [ds.read_clip(n) for n in ds.names()]
        skeleton = ds.skeleton if clips or "skeleton" in ds.h5 else None
    _json_clean(summary)
    _format_ok(summary)
    if skeleton is not None:
        need(bool(np.all(np.isfinite(skeleton.offsets))) and len(set(skeleton.joints)) == skeleton.n_joints, "skeleton")
    for c in clips:
        check_clip(c, skeleton.n_joints)
    _json_clean(run_qa(path))


# --- motion files ----------------------------------------------------------------------------------------
def bvh(path: Path) -> None:
    from collector.mocap.bvh import read_bvh
    from collector.mocap.importer import ImportOptions, Take, import_take

    clip = read_bvh(path)
    need(clip.n_frames >= 1 and len(set(clip.joints)) == clip.n_joints, "frames / joint names")
    need(all(p < j for j, p in enumerate(clip.parents)) and clip.parents[0] == -1, "parents")
    need(1e-4 <= clip.frame_time <= 1.0, f"frame time {clip.frame_time}")
    need(bool(np.all(np.isfinite(clip.offsets))) and bool(np.all(np.isfinite(clip.local_pos))), "offsets / positions")
    need(_unit(clip.local_rot), "local rotations")
    gp, gq = clip.fk()
    need(bool(np.all(np.isfinite(gp))) and _unit(gq), "forward kinematics")
    result = import_take(Take(path), ImportOptions())  # import-mocap without a mapping: the report
    need(result.ok, f"the import failed after the read succeeded: {result.error}")
    _json_clean(result.report)


def _markers_ok(m, bound: float | None) -> None:
    pos = m.positions
    need(pos.ndim == 3 and pos.shape[2] == 3 and len(m.labels) == pos.shape[1], "marker shapes")
    need(np.isfinite(m.rate) and m.rate > 0, f"rate {m.rate}")
    need(bool(np.all(np.isfinite(pos) | np.isnan(pos))), "positions hold infinities")
    if bound is not None:
        need(bool(np.all(np.nan_to_num(np.abs(pos)) <= bound)), "positions beyond the bound")
        need(1.0 <= m.rate <= 1e4, f"rate {m.rate}")
    need(m.residuals.shape == pos.shape[:2], "residuals shape")
    for v in m.model_outputs.values():
        need(v.shape == (pos.shape[0], 3) and bool(np.all(np.isfinite(v) | np.isnan(v))), "model outputs")


def nexus_csv(path: Path) -> None:
    from collector.mocap.nexus_csv import read_nexus_csv

    _markers_ok(read_nexus_csv(path), 1e9)


def c3d(path: Path) -> None:
    from collector.mocap.c3d import read_c3d

    _markers_ok(read_c3d(path), None)


# --- bundles -------------------------------------------------------------------------------------------
def _gesture(run: Path) -> None:
    from touche.runtime.recognizer import GestureRecognizer, StreamingConvNet

    for compiled in (True, False):
        StreamingConvNet.compiled = compiled
        try:
            rec = GestureRecognizer.load(run)
        finally:
            StreamingConvNet.compiled = True
        pose = np.array([0.0, 1.7, 0.0, 0.0, 0.0, 0.0, 1.0])
        for i in range(12):
            hand = pose + [0.1 * np.sin(i / 3), -0.4, -0.3, 0, 0, 0, 0]
            r = rec.update(pose, hand, hand)
            need(bool(np.all(np.isfinite(r.probs))) and abs(r.probs.sum() - 1) < 1e-6, "probabilities")
            need(0.0 <= r.progress <= 1.0, f"progress {r.progress}")


def _defence(run: Path) -> None:
    from touche.runtime.synthesis import CharacterPose, DefenceNetwork, DefenceSynthesizer

    net = DefenceNetwork.load(run)
    sk = net.skeleton
    n = sk.n_joints
    pose = CharacterPose(sk.rest_positions(), np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)), np.array([[0.3, 1.8, 0.4], [0.0, 1.1, 0.2]]))
    synth = DefenceSynthesizer(net, pose)
    for i in range(4):
        out = synth.step(np.array([[0.1 * i, 1.5, 0.6], [0.2, 1.2, 1.5]]))
        need(bool(np.all(np.isfinite(out.joint_pos))) and bool(np.all(np.isfinite(out.sword))), "the pose is not finite")


def bundle(run: Path) -> None:
    if (run / "gesture.json").exists():
        _gesture(run)
    else:
        _defence(run)


TARGETS = {"gestures_h5": gestures_h5, "mocap_h5": mocap_h5, "bvh": bvh, "nexus_csv": nexus_csv, "c3d": c3d, "bundle": bundle}
