"""Broken inputs each give one clear error line naming the file, and a non-zero exit code."""

import subprocess
import sys

import h5py
import numpy as np
import pytest

from tests.data.helpers import make_stream
from touche.data import Dataset


def _good(path):
    with Dataset.create(path, "gestures") as ds:
        ds.write_stream(make_stream())
    return path


def _run_info(path):
    return subprocess.run([sys.executable, "-m", "studio", "info", str(path)], capture_output=True, text=True, timeout=60)


def _break_truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 3])


def _break_kind(path):
    with h5py.File(path, "r+") as f:
        f.attrs["kind"] = "video"


def _break_format(path):
    with h5py.File(path, "r+") as f:
        f.attrs["format"] = "something-else"


def _break_schema(path):
    with h5py.File(path, "r+") as f:
        f.attrs["schema"] = 7


def _break_missing(path):
    with h5py.File(path, "r+") as f:
        del f["streams/s0/progress"]


def _break_lengths(path):
    with h5py.File(path, "r+") as f:
        del f["streams/s0/button"]
        f["streams/s0/button"] = np.zeros(10, bool)


def _break_nan(path):
    with h5py.File(path, "r+") as f:
        f["streams/s0/left"][17, 4] = np.nan


def _break_huge(path):
    with h5py.File(path, "r+") as f:
        del f["streams/s0/head"]
        f["streams/s0"].create_dataset("head", shape=(10**12, 7), dtype="f4", chunks=(1024, 7))


def _break_text(path):
    path.write_text("this is not hdf5\n")


CASES = {
    "truncated": (_break_truncate, "truncated or damaged|not an HDF5"),
    "wrong kind": (_break_kind, "kind 'video'"),
    "wrong format": (_break_format, "not a Touché dataset"),
    "wrong schema": (_break_schema, "schema version 7"),
    "missing dataset": (_break_missing, "no dataset 'progress'"),
    "mismatched lengths": (_break_lengths, "mismatched lengths"),
    "nan quaternion": (_break_nan, "NaN"),
    "absurd size": (_break_huge, "absurd"),
    "not hdf5": (_break_text, "not an HDF5 file"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_broken_file_gives_one_clear_line(tmp_path, case):
    breaker, pattern = CASES[case]
    path = _good(tmp_path / "broken.h5")
    breaker(path)
    r = _run_info(path)
    assert r.returncode == 2, r.stdout
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert str(path) in lines[0]
    assert "Traceback" not in r.stderr
    import re

    assert re.search(pattern, lines[0]), lines[0]


def test_missing_file_is_one_line(tmp_path):
    r = _run_info(tmp_path / "nope.h5")
    assert r.returncode == 2 and "no such file" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_good_file_info_and_json(tmp_path):
    path = _good(tmp_path / "ok.h5")
    r = _run_info(path)
    assert r.returncode == 0, r.stderr
    assert "gestures" in r.stdout and "900 fr" in r.stdout
    r = subprocess.run([sys.executable, "-m", "studio", "info", str(path), "--json"], capture_output=True, text=True, timeout=60)
    import json

    s = json.loads(r.stdout)
    assert s["kind"] == "gestures" and s["frames"] == 900 and s["class_counts"]["right"] == 1
