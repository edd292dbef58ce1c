"""Hostile and damaged BVH and Nexus CSV files: one line each, memory tied to the
bytes really there, NaN motion refused (in report-only import too). Files built here."""

from __future__ import annotations

import subprocess
import sys
import tracemalloc
from pathlib import Path

import pytest

from collector.mocap.bvh import BvhError, read_bvh
from collector.mocap.c3d import MocapReadError
from collector.mocap.nexus_csv import read_nexus_csv

ROOT = Path(__file__).resolve().parents[2]

HIERARCHY = """HIERARCHY
ROOT Hips
{
OFFSET 0 0 0
CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
JOINT Arm
{
OFFSET 10 0 0
CHANNELS 3 Zrotation Xrotation Yrotation
End Site
{
OFFSET 5 0 0
}
}
}
"""
MOTION = "MOTION\nFrames: 2\nFrame Time: 0.01\n0 0 0 0 0 0 0 0 0\n1 2 3 4 5 6 7 8 9\n"


def _bvh(tmp_path, text: str) -> Path:
    p = tmp_path / "take.bvh"
    p.write_text(text)
    return p


BVH_CASES = {
    "NaN motion": (HIERARCHY + MOTION.replace("4 5 6", "4 nan 6"), "NaN or infinite values (frame 2, channel 5)"),
    "infinite motion": (HIERARCHY + MOTION.replace("7 8", "inf 8"), "NaN or infinite"),
    "huge angle": (HIERARCHY + MOTION.replace("7 8", "1e300 8"), "angle beyond"),
    "NaN offset": (HIERARCHY.replace("OFFSET 10 0 0", "OFFSET 10 nan 0") + MOTION, "offset 'nan'"),
    "frames without channels": ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\n}\nMOTION\nFrames: 10000000\nFrame Time: 0.01\n", "holds no motion"),
    "frames beyond the data": (HIERARCHY + MOTION.replace("Frames: 2", "Frames: 90000000"), "holds far fewer values"),
    "a 5000-digit frame count": (HIERARCHY + MOTION.replace("Frames: 2", "Frames: " + "9" * 5000), "lacks 'Frames:'"),
    "frame time 1e-300": (HIERARCHY + MOTION.replace("0.01", "1e-300"), "frame time"),
    "frame time NaN": (HIERARCHY + MOTION.replace("0.01", "nan"), "frame time 'nan'"),
    "repeated channel": (HIERARCHY.replace("Zrotation Xrotation Yrotation", "Zrotation Zrotation Yrotation") + MOTION,
                         "unknown or repeated channels"),
    "seven channels": (HIERARCHY.replace("CHANNELS 3", "CHANNELS 7") + MOTION, "declares '7' channels"),
    "channels in an End Site": (HIERARCHY.replace("OFFSET 5 0 0", "OFFSET 5 0 0\nCHANNELS 1 Xrotation") + MOTION, "CHANNELS out of place"),
    "a joint without '{'": (HIERARCHY.replace("JOINT Arm\n{", "JOINT Arm\nJOINT Hand\n{") + MOTION, "expected '{'"),
    "a joint named twice": (HIERARCHY.replace("JOINT Arm", "JOINT Hips") + MOTION, "names the joint 'Hips' twice"),
    "two roots": (HIERARCHY + HIERARCHY.split("\n", 1)[1] + MOTION, "one ROOT first"),
}


def _one_line_within_memory(read, error: type, path: Path, pattern: str) -> None:
    tracemalloc.start()
    try:
        with pytest.raises(error) as e:
            read(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert pattern in str(e.value) and str(path) in str(e.value) and "\n" not in str(e.value), str(e.value)
    assert peak < 50 << 20  # nothing sized from the claims before they were checked


@pytest.mark.parametrize("case", list(BVH_CASES))
def test_bad_bvh_is_one_line(tmp_path, case):
    text, pattern = BVH_CASES[case]
    _one_line_within_memory(read_bvh, BvhError, _bvh(tmp_path, text), pattern)


def test_report_only_import_refuses_nan_motion(tmp_path):
    p = _bvh(tmp_path, HIERARCHY + MOTION.replace("4 5 6", "4 nan 6"))
    r = subprocess.run([sys.executable, "-m", "studio", "import-mocap", str(p)], capture_output=True, text=True, cwd=ROOT,
                       timeout=120)
    assert r.returncode == 2 and "NaN" in r.stderr and "0 of 1 files imported" in r.stdout


def test_a_valid_bvh_still_reads(tmp_path):
    clip = read_bvh(_bvh(tmp_path, HIERARCHY + MOTION))
    assert clip.n_frames == 2 and clip.joints == ("Hips", "Arm") and clip.rate == pytest.approx(100.0)


CSV_HEAD = "Trajectories\n100\n,,S:A,,,S:B,,\nFrame,Sub Frame,X,Y,Z,X,Y,Z\n,,mm,mm,mm,mm,mm,mm\n"
ROWS = "1,0,1,2,3,4,5,6\n2,0,1,2,3,4,5,6\n3,0,1,2,3,,,\n"


def _csv(tmp_path, text: str) -> Path:
    p = tmp_path / "trial.csv"
    p.write_text(text)
    return p


CSV_CASES = {
    "a frame number of 10^15": (CSV_HEAD + ROWS + "1000000000000000,0,1,2,3,4,5,6\n", "frame '1000000000000000'"),
    "a frame far beyond the rows": (CSV_HEAD + ROWS + "90000000,0,1,2,3,4,5,6\n", "only 4 rows are there"),
    "a sub frame of 10^7": (CSV_HEAD + "1,10000000,1,2,3,4,5,6\n", "sub frame '10000000'"),
    "a negative sub frame": (CSV_HEAD + "1,-1,1,2,3,4,5,6\n", "sub frame '-1'"),
    "an infinite frame": (CSV_HEAD + "inf,0,1,2,3,4,5,6\n", "frame 'inf'"),
    "a fractional frame": (CSV_HEAD + "1.5,0,1,2,3,4,5,6\n", "frame '1.5'"),
    "a rate of 1e-300": (CSV_HEAD.replace("100", "1e-300") + ROWS, "rate '1e-300'"),
    "an infinite cell": (CSV_HEAD + ROWS.replace("4,5,6", "4,inf,6", 1), "not a finite coordinate"),
    "a cell of 1e300": (CSV_HEAD + ROWS.replace("4,5,6", "4,1e300,6", 1), "not a finite coordinate"),
    "a text cell": (CSV_HEAD + ROWS.replace("4,5,6", "4,x,6", 1), "cell 'x' is not a number"),
    "a repeated frame": (CSV_HEAD + ROWS + "2,0,1,2,3,4,5,6\n", "repeats a frame or goes back"),
    "frames out of order": (CSV_HEAD + "2,0,1,2,3,4,5,6\n1,0,1,2,3,4,5,6\n", "repeats a frame or goes back"),
    "unknown units": (CSV_HEAD.replace(",,mm,mm,mm,mm,mm,mm", ",,mm,mm,mm,ft,ft,ft") + ROWS, "label 'S:B' has units 'ft'"),
    "a truncated header": ("Trajectories\n100\n,,S:A,,\n", "truncated before its header rows"),
}


@pytest.mark.parametrize("case", list(CSV_CASES))
def test_bad_nexus_csv_is_one_line(tmp_path, case):
    text, pattern = CSV_CASES[case]
    _one_line_within_memory(read_nexus_csv, MocapReadError, _csv(tmp_path, text), pattern)


def test_a_nan_cell_is_a_gap_like_an_empty_one(tmp_path):
    m = read_nexus_csv(_csv(tmp_path, CSV_HEAD + ROWS.replace("4,5,6", "nan,5,6", 1)))
    assert m.missing[0, 1] and not m.missing[0, 0] and m.missing[2, 1]


def test_every_real_motion_file_reads_or_gives_one_line(shared_data):
    files = sorted(shared_data.rglob("*.bvh")) + sorted(shared_data.rglob("*.csv"))
    assert files
    for f in files:
        r = subprocess.run([sys.executable, "-m", "studio", "import-mocap", str(f), "--quiet"], capture_output=True,
                           text=True, cwd=ROOT, timeout=300)
        assert r.returncode == 0 and "1 of 1 files imported" in r.stdout, (f, r.stderr)
