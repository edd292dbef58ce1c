"""QA flags the values a damaged recording can hold: NaN or infinite positions and
zero (or NaN) quaternions, in gestures and mocap files, with a report that stays valid JSON."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from labeler.qa import run_qa
from tests.data.helpers import make_clip, make_stream
from touche.data import Dataset
from touche.skeleton import default_skeleton


def _gestures(path: Path) -> Path:
    with Dataset.create(path, "gestures") as ds:
        ds.write_stream(make_stream())
    with h5py.File(path, "r+") as f:
        f["streams/s0/right"][120:125, 1] = np.nan  # inside the first segment
        f["streams/s0/left"][600, 0] = np.inf
        f["streams/s0/head"][700:702, 3:] = 0.0  # a zero quaternion, as unwritten rows hold
    return path


def test_nan_positions_and_zero_quaternions_are_flagged(tmp_path):
    report = run_qa(_gestures(tmp_path / "g.h5"))
    spans = {(e["start"], e["stop"]): e["reasons"] for e in report["suspicious"] if e["details"].get("frames")}
    assert spans == {(120, 125): ["not_finite"], (600, 601): ["not_finite"], (700, 702): ["bad_rotation"]}
    assert report["summary"]["by_reason"]["not_finite"] == 2 and report["summary"]["by_reason"]["bad_rotation"] == 1
    json.dumps(report, allow_nan=False)  # the segment over the NaN frames has no NaN motion numbers


def test_mocap_zero_quaternions_are_flagged(tmp_path):
    path = tmp_path / "m.h5"
    with Dataset.create(path, "mocap") as ds:
        ds.write_skeleton(default_skeleton())
        ds.write_clip(make_clip("ok"))
        ds.write_clip(make_clip("rot"))
        ds.write_clip(make_clip("pos"))
    with h5py.File(path, "r+") as f:
        f["clips/rot/joint_rot"][10, 3] = 0.0
        f["clips/pos/joint_pos"][10, 3, 1] = np.nan
    report = run_qa(path)
    reasons = {e["stream"]: e["reasons"] for e in report["suspicious"]}
    assert reasons == {"rot": ["bad_rotation"], "pos": ["not_finite"]}
    json.dumps(report, allow_nan=False)
