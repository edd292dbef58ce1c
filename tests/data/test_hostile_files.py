"""Hostile and damaged HDF5 files: each is refused with one line, never followed,
allocated, hung on or silently accepted. Every file is built here, in code."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from tests.data.helpers import make_clip, make_stream
from touche.data import Dataset, DatasetError, probe
from touche.data.h5checks import hdf5_errors
from touche.skeleton import default_skeleton

ROOT = Path(__file__).resolve().parents[2]


def _gestures(path: Path, **kw) -> Path:
    with Dataset.create(path, "gestures") as ds:
        ds.write_stream(make_stream(**kw))
    return path


def _mocap(path: Path) -> Path:
    with Dataset.create(path, "mocap") as ds:
        ds.write_skeleton(default_skeleton())
        ds.write_clip(make_clip("a1", n=40, kind="attack", direction=2))
        ds.write_clip(make_clip("d1", n=40))
    return path


def _info(path: Path, env: dict | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "studio", "info", str(path)], capture_output=True, text=True, cwd=ROOT,
                          env={**os.environ, "PYTHONPATH": str(ROOT), **(env or {})}, timeout=timeout)


def _one_line(r: subprocess.CompletedProcess, path: Path, pattern: str) -> str:
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert str(path) in lines[0] and pattern in lines[0], lines[0]
    return lines[0]


def _edit(path: Path, fn) -> Path:
    with h5py.File(path, "r+") as f:
        fn(f)
    return path


# --- links, external data, filters ----------------------------------------------------------------
def _external_link(f):
    f["streams/s0/evil"] = h5py.ExternalLink("/etc/hostname", "/")


def _external_storage(f):
    f["streams/s0"].create_dataset("frame_flags", shape=(900,), dtype="u1", external=[("/etc/hostname", 0, 900)])


def _soft_loop(f):
    f["streams/s0/a"] = h5py.SoftLink("/streams/s0/b")
    f["streams/s0/b"] = h5py.SoftLink("/streams/s0/a")


def _virtual(f):
    layout = h5py.VirtualLayout(shape=(900,), dtype="f4")
    layout[...] = h5py.VirtualSource("/etc/elsewhere.h5", "/x", shape=(900,))
    del f["streams/s0/progress"]
    f["streams/s0"].create_virtual_dataset("progress", layout)


def _scaleoffset(f):
    data = f["streams/s0/label"][()]
    del f["streams/s0/label"]
    f["streams/s0"].create_dataset("label", data=data, chunks=(900,), scaleoffset=0)


def _huge_unallocated(f):
    del f["streams/s0/head"]
    f["streams/s0"].create_dataset("head", shape=(10**8, 7), dtype="f4", chunks=(4096, 7))


def _huge_chunks(f):
    del f["streams/s0/head"]
    f["streams/s0"].create_dataset("head", shape=(900, 7), maxshape=(None, 7), dtype="f4", chunks=(2**24, 7))


REFUSED = {
    "external link": (_external_link, "external link to /etc/hostname"),
    "external storage": (_external_storage, "external file '/etc/hostname'"),
    "soft link loop": (_soft_loop, "soft link"),
    "virtual dataset": (_virtual, "virtual dataset"),
    "unknown filter": (_scaleoffset, "HDF5 filter 6"),
    "10^8 rows, no data": (_huge_unallocated, "the file holds"),
    "chunks of 448 MB": (_huge_chunks, "chunks of"),
}


@pytest.mark.parametrize("case", list(REFUSED))
def test_links_external_data_and_absurd_sizes_are_refused(tmp_path, case):
    breaker, pattern = REFUSED[case]
    path = _edit(_gestures(tmp_path / "hostile.h5"), breaker)
    _one_line(_info(path), path, pattern)
    with pytest.raises(DatasetError, match=pattern.split("'")[0]):  # in-process too, isolated read or not
        Dataset.open(path)


def test_augment_never_copies_an_external_file_into_its_output(tmp_path):
    path = _edit(_gestures(tmp_path / "in.h5"), _external_storage)
    r = subprocess.run([sys.executable, "-m", "studio", "augment", str(path), "--out", str(tmp_path / "out.h5"),
                        "--factor", "1", "--no-progress"], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 2 and "external file" in r.stderr and not (tmp_path / "out.h5").exists()


# --- values silently accepted before ----------------------------------------------------------------
def _attr(key, value, obj="streams/s0"):
    return lambda f: f[obj].attrs.__setitem__(key, value)


def _poke(name, index, value):
    def poke(f):
        f[name][index] = value
    return poke


SILENT = {
    "handedness both": (_attr("handedness", "both"), "handedness 'both'"),
    "negative height": (_attr("height_m", -1.0), "height_m -1.0"),
    "NaN height": (_attr("height_m", np.nan), "height_m nan"),
    "schema 1.9": (_attr("schema", 1.9, "/"), "schema version 1.9"),
    "fps 1e-300": (_attr("fps", 1e-300), "fps 1e-300"),
    "NaN progress": (_poke("streams/s0/progress", 150, np.nan), "progress holds NaN"),
    "progress above 1": (_poke("streams/s0/progress", 150, 1.7), "progress does not rise"),
    "segment label 9": (lambda f: f["streams/s0/segments"].__setitem__(0, (100, 190, 9, 3, 0)), "labels must be gesture classes"),
}


@pytest.mark.parametrize("case", list(SILENT))
def test_invalid_values_are_refused(tmp_path, case):
    breaker, pattern = SILENT[case]
    path = _edit(_gestures(tmp_path / "bad.h5"), breaker)
    _one_line(_info(path), path, pattern)
    with pytest.raises(DatasetError, match=pattern.replace("(", r"\(")):  # and by the trainers' reads
        with Dataset.open(path) as ds:
            ds.read_stream("s0")


def test_nan_progress_of_a_hand_edited_stream_is_refused(tmp_path):
    path = _gestures(tmp_path / "edited.h5", attrs={"progress_edited": True})
    _edit(path, _poke("streams/s0/progress", 120, np.nan))
    with pytest.raises(DatasetError, match="progress holds NaN"):
        with Dataset.open(path) as ds:
            ds.read_stream("s0")


MOCAP = {
    "NaN t": (_poke("clips/d1/t", 5, np.nan), "t holds NaN"),
    "decreasing t": (_poke("clips/d1/t", 5, 0.0), "not strictly increasing"),
    "direction -1": (_attr("direction", -1, "clips/a1"), "direction -1"),
    "direction 2.5": (_attr("direction", 2.5, "clips/a1"), "direction 2.5"),
    "NaN offset": (_poke("skeleton/offsets", (3, 1), np.nan), "offsets hold NaN"),
}


@pytest.mark.parametrize("case", list(MOCAP))
def test_invalid_mocap_values_are_refused(tmp_path, case):
    breaker, pattern = MOCAP[case]
    path = _edit(_mocap(tmp_path / "bad.h5"), breaker)
    _one_line(_info(path), path, pattern)


# --- names --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["grp/sub", "a\nb", "x\u202etxt.h5", ".", "..", "", " s0"])
def test_bad_stream_names_are_refused_when_written(tmp_path, name):
    with Dataset.create(tmp_path / "n.h5", "gestures") as ds, pytest.raises(DatasetError, match="name"):
        ds.write_stream(make_stream(name=name))


def test_names_that_would_spoof_info_are_refused_and_text_is_escaped(tmp_path):
    path = _gestures(tmp_path / "spoof.h5")
    _edit(path, lambda f: f.move("streams/s0", "streams/s0\nstreams   99 fake"))
    line = _one_line(_info(path), path, "stream name")
    assert "\\n" in line  # escaped: still one line
    ok = _edit(_gestures(tmp_path / "subject.h5"), _attr("subject", "evil\u202e\x1b[2J"))
    r = _info(ok)
    assert r.returncode == 0 and "\\u202e" in r.stdout and "\x1b" not in r.stdout and "\u202e" not in r.stdout


# --- damage past the header: every read gives the one line ------------------------------------------------
def _corrupt_chunk(path: Path, name: str) -> Path:
    with h5py.File(path, "r") as f:
        info = f[name].id.get_chunk_info(0)
    data = bytearray(path.read_bytes())
    for i in range(info.byte_offset + 8, info.byte_offset + min(info.size, 64)):
        data[i] ^= 0x5A
    path.write_bytes(bytes(data))
    return path


def test_a_filter_error_in_the_data_is_one_line_in_every_read(tmp_path, monkeypatch):
    path = _corrupt_chunk(_gestures(tmp_path / "chunk.h5"), "streams/s0/right")
    _one_line(_info(path), path, "damaged HDF5 data")
    monkeypatch.setenv("TOUCHE_HDF5_ISOLATION", "0")  # the in-process reads convert the error themselves
    with Dataset.open(path) as ds:
        for read in (ds.check, lambda: ds.read_stream("s0"), lambda: ds.read_frames("s0", "right")):
            with pytest.raises(DatasetError, match="damaged HDF5 data"):
                read()


def test_hdf5_errors_become_dataset_errors():
    with pytest.raises(DatasetError, match=r"x.h5: damaged HDF5 data in /a \(open object \(boom\)\)"):
        with hdf5_errors("x.h5", "/a"):
            raise KeyError("Unable to synchronously open object (boom)")


@pytest.mark.timeout(180)
def test_a_corruption_that_makes_libhdf5_spin_is_bounded(tmp_path):
    """Three bytes of a mocap file (found by the fuzzer: a hang) send libhdf5 into
    an endless allocation in-process; the isolated first read ends it with one line."""
    path = _mocap(tmp_path / "spin.h5")
    data = bytearray(path.read_bytes())
    for offset, value in ((8259, 0o362), (22446, 0o174), (50030, 0o374)):
        if offset < len(data):
            data[offset] = value
    path.write_bytes(bytes(data))
    r = _info(path, timeout=150)
    assert r.returncode in (0, 2) and "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) <= 1


def test_a_stuck_isolated_read_times_out_and_the_reader_restarts(tmp_path):
    good = _gestures(tmp_path / "good.h5")
    probe._SERVER.ask({"path": str(good), "mode": "dataset"}, timeout=60)  # started
    reply = probe._SERVER.ask({"path": str(good), "mode": "dataset"}, timeout=1e-4)  # no read is this fast
    assert reply == {"verdict": "timeout"}
    assert "did not finish reading it within 0 s" in probe._explain(reply, 1e-4)
    assert probe._SERVER.ask({"path": str(good), "mode": "dataset"}, timeout=60)["verdict"] == "ok"


def test_the_isolated_read_reports_a_memory_cap_and_a_crash():
    assert "more than" in probe._explain({"verdict": "memory"}, 20)
    assert "crashes the HDF5 library (SIGSEGV)" in probe._explain({"verdict": "crash", "signal": "SIGSEGV"}, 20)


def test_no_filter_plugin_can_be_loaded_after_an_open(tmp_path):
    with Dataset.open(_gestures(tmp_path / "p.h5")):
        assert h5py.h5pl.size() == 0


# --- temporary files ------------------------------------------------------------------------------------
def test_a_planted_temporary_link_is_never_written_through(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    target = tmp_path / "out.h5"
    (tmp_path / f".out.h5.tmp-{os.getpid()}").symlink_to(victim)
    _gestures(target)
    assert victim.read_text() == "precious"
    with Dataset.open(target) as ds:
        assert ds.names() == ["s0"]
