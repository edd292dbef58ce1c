"""C3D files of every vendor's kind and damaged ones, built in code (``c3d_bytes``): each reads to
the right data or fails with one clean line, and no library can take the caller down."""

from __future__ import annotations

import struct
import warnings

import numpy as np
import pytest

from collector.mocap.c3d import MocapReadError, read_c3d
from collector.mocap.c3d_format import C3DFormatError, parse_c3d
from collector.mocap.c3d_isolated import read_isolated
from collector.mocap.clean import clean
from collector.mocap.importer import ImportOptions, Take, import_take
from tests.mocap.c3d_bytes import C3D, Param, chars, find_record, floats


def _points(T: int = 60, M: int = 3, seed: int = 0) -> np.ndarray:
    P = np.random.default_rng(seed).normal(size=(T, M, 3)) * 200.0
    P[10:14, 1] = np.nan
    return P


def _one_line(e: pytest.ExceptionInfo, path) -> str:
    msg = str(e.value)
    assert "\n" not in msg and str(path) in msg
    return msg


def test_scalar_and_zero_dimension_parameters(tmp_path):
    """Vicon writes POINT:LONG_FRAMES (and some writers USED, RATE, ...) with no dimensions; a
    zero dimension is an empty value. The c3d package's arrays assert on scalars."""
    P = _points()
    f = tmp_path / "scalar.c3d"
    C3D(P, ["A", "B", "C"], scalar_used=True, extra=[
        floats("POINT", "LONG_FRAMES", [60.0], ()),
        Param("POINT", "ANGLES", -1, (0, 0), b""),  # zero dimensions: no model outputs
        Param("SUBJECTS", "NAMES", -1, (4, 0), b""),
    ]).write(f)
    m = read_c3d(f)
    assert m.n_frames == 60 and m.labels == ("A", "B", "C") and not m.model_outputs
    np.testing.assert_allclose(m.positions, P, atol=1e-3)
    content = parse_c3d(f)
    assert content.params["POINT"]["LONG_FRAMES"].tolist() == [60.0] and content.params["SUBJECTS"]["NAMES"] == []
    import c3d as c3dpkg

    with open(f, "rb") as handle, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(AssertionError):  # the bug this guards against
            _ = c3dpkg.Reader(handle).get("POINT:LONG_FRAMES").float_array
    assert read_isolated(f, "c3d").params["POINT"]["LONG_FRAMES"].tolist() == [60.0]


def test_duplicate_labels_are_kept_and_made_unique_by_cleaning(tmp_path):
    P = _points(M=4)
    f = tmp_path / "dup.c3d"
    C3D(P, ["S:LASI", "S:RASI", "S:LASI", "LKneeAngles"], extra=[chars("POINT", "ANGLES", ["LKneeAngles"])]).write(f)
    m = read_c3d(f)
    assert m.labels == ("S:LASI", "S:RASI", "S:LASI") and m.meta["duplicate_labels"] == ["S:LASI"]
    assert list(m.model_outputs) == ["LKneeAngles"]
    cleaned, report = clean(m, {"target_rate": None, "lowpass_hz": None})
    assert cleaned.labels == ("S:LASI", "S:RASI", "S:LASI_2") and report["labels"]["renamed"] == {"S:LASI": "S:LASI_2"}


def test_long_frames_beyond_65535_with_a_scalar_count(tmp_path):
    T = 66_000
    P = np.zeros((T, 2, 3))
    P[:, 0, 0] = np.arange(T)  # the frame index in X shows the order
    P[65_990:66_000, 1] = np.nan
    f = tmp_path / "long.c3d"
    C3D(P, ["a", "b"], rate=200.0, header_last_frame=65_535, extra=[floats("POINT", "LONG_FRAMES", [float(T)], ())]).write(f)
    m = read_c3d(f)
    assert m.n_frames == T and m.missing.sum() == 10 and m.missing[65_990:, 1].all()
    np.testing.assert_allclose(m.positions[:, 0, 0], np.arange(T))


@pytest.mark.parametrize("field", ["ACTUAL_END_FIELD", "ACTUAL_START_FIELD"])
def test_a_nan_trial_field_is_ignored_not_a_traceback(tmp_path, field):
    # found by the fuzz suite: TRIAL:ACTUAL_END_FIELD stored as NaN floats
    f = tmp_path / "nan_trial.c3d"
    other = "ACTUAL_START_FIELD" if field == "ACTUAL_END_FIELD" else "ACTUAL_END_FIELD"
    C3D(_points(T=120), ["A", "B", "C"], extra=[floats("TRIAL", field, [np.nan, np.nan]),
                                                floats("TRIAL", other, [1.0, 0.0])]).write(f)
    assert read_c3d(f).n_frames == 120


def test_non_integer_rate(tmp_path):
    f = tmp_path / "ntsc.c3d"
    C3D(_points(T=120), ["A", "B", "C"], rate=59.94).write(f)
    m = read_c3d(f)
    assert m.rate == 59.94  # what the writer meant, not float32's 59.939998...
    cleaned, report = clean(m, {"target_rate": 30.0})
    assert cleaned.rate == 30.0 and report["resample"]["frames_out"] == int(np.floor(119 * 30 / 59.94)) + 1


def test_analog_only_file_reads_with_no_markers_and_imports_cleanly(tmp_path):
    T = 50
    analog = np.random.default_rng(1).normal(size=(T, 6))  # six channels, one sample per frame
    f = tmp_path / "forceplate.c3d"
    C3D(np.zeros((T, 0, 3)), [], analog=analog).write(f)
    m = read_c3d(f)
    assert m.n_markers == 0 and m.n_frames == T and m.rate == 100.0
    r = import_take(Take(f), ImportOptions())
    assert r.ok and r.report["summary"]["markers"] == 0
    from collector.mocap.mapping import load_mapping

    r = import_take(Take(f), ImportOptions(mapping=load_mapping("vicon_plug_in_gait")))
    assert not r.ok and "no markers to map" in r.error and "\n" not in r.error


def _mutated(tmp_path, name: str, offset_in_record: int, value: int) -> tuple:
    raw = bytearray(C3D(_points(), ["A", "B", "C"]).to_bytes())
    i = find_record(bytes(raw), name)
    at = i + 2 + raw[i] + 2 + offset_in_record  # after the name and the offset word
    raw[at] = value
    f = tmp_path / f"{name}_{offset_in_record}_{value}.c3d"
    f.write_bytes(bytes(raw))
    return f


@pytest.mark.parametrize("name, value", [("LABELS", 3), ("RATE", 0x7F), ("UNITS", 2), ("SCALE", 8)])
def test_mutated_type_byte_gives_one_line(tmp_path, name, value):
    """A parameter's type byte changed (the byte that made ezc3d crash)."""
    f = _mutated(tmp_path, name, 0, value)
    with pytest.raises(MocapReadError) as e:
        read_c3d(f)
    msg = _one_line(e, f)
    assert name in msg and "cannot read this C3D" in msg


def test_a_dimension_count_that_crashes_ezc3d_cannot_reach_the_caller(tmp_path):
    """POINT:SCALE's dimension count set to 252: ezc3d 1.7 dies of a segmentation fault on it
    (found by mutating files like these). Our reader refuses it in one line; ezc3d, run in its
    child process, crashes there and the caller gets one line too."""
    import subprocess
    import sys

    f = _mutated(tmp_path, "SCALE", 1, 252)
    with pytest.raises(MocapReadError) as e:
        read_c3d(f)
    assert "parameter SCALE has 252 dimensions, more than its record holds" in _one_line(e, f)
    direct = subprocess.run([sys.executable, "-c", f"import ezc3d; ezc3d.c3d({str(f)!r})"], capture_output=True, check=False)
    with pytest.raises(C3DFormatError) as iso:
        read_isolated(f, "ezc3d")
    assert "\n" not in iso.value.problem
    if direct.returncode < 0:  # ezc3d still crashes on it
        assert f"ezc3d crashed (signal {-direct.returncode})" == iso.value.problem


def test_a_type_that_turns_text_into_numbers_is_refused(tmp_path):
    f = _mutated(tmp_path, "LABELS", 0, 1)  # char -> byte: still a valid record
    with pytest.raises(MocapReadError, match="POINT:LABELS holds numbers"):
        read_c3d(f)


def test_parameter_dimensions_cannot_ask_for_memory(tmp_path):
    """Dimensions of 255 x 255 x 255 floats (66 MB) in a 2 KB file: refused before allocating."""
    raw = bytearray(C3D(_points(T=5), ["A", "B", "C"]).to_bytes())
    i = find_record(bytes(raw), "RATE")
    k = i + 2 + raw[i] + 2
    raw[k + 1 : k + 3] = bytes([3, 255])  # three dimensions; the next two bytes follow
    raw[k + 3 : k + 5] = bytes([255, 255])
    f = tmp_path / "huge_dims.c3d"
    f.write_bytes(bytes(raw))
    with pytest.raises(MocapReadError) as e:
        read_c3d(f)
    assert "parameter RATE claims 66325500 bytes, its record holds" in _one_line(e, f)


def test_frames_the_file_does_not_hold_are_refused(tmp_path):
    f = tmp_path / "short.c3d"
    C3D(_points(T=20), ["A", "B", "C"], header_last_frame=5000).write(f)
    with pytest.raises(MocapReadError) as e:
        read_c3d(f)
    assert "claims 5,000 frames of 3 points but the point data holds 20" in _one_line(e, f)


def test_unknown_processor_falls_back_to_the_libraries_and_fails_in_one_line(tmp_path):
    raw = bytearray(C3D(_points(), ["A", "B", "C"]).to_bytes())
    raw[512 + 3] = 90  # not Intel, DEC or MIPS: our reader passes it on
    f = tmp_path / "proc.c3d"
    f.write_bytes(bytes(raw))
    with pytest.raises(C3DFormatError) as e:
        parse_c3d(f)
    assert not e.value.corrupt
    with pytest.raises(MocapReadError) as e:
        read_c3d(f)
    msg = _one_line(e, f)
    assert "processor byte 90" in msg and "ezc3d" in msg and "c3d:" in msg


def test_a_file_that_hangs_ezc3d_is_read_at_once_and_ezc3d_given_up(tmp_path):
    """POINT:DATA_START's description length byte set to 219 (found by mutation): ezc3d 1.7 spins
    on it for minutes. The record's offset is sound, so our reader does not need the
    description and reads the file; ezc3d in its child is stopped at its time limit."""
    f = _mutated(tmp_path, "DATA_START", 5, 219)  # type, dims, 2 bytes of value, description length
    m = read_c3d(f)
    assert m.n_frames == 60 and m.meta["reader"] == "touche"
    with pytest.raises(C3DFormatError) as e:
        read_isolated(f, "ezc3d", timeout=2.0)
    # stopped by its time limit, or sooner by its memory cap, whichever comes first on this machine
    assert e.value.problem in ("ezc3d took more than 2 s", "ezc3d: RuntimeError: std::bad_alloc")


def test_a_slow_library_is_given_up_within_its_time_limit(tmp_path):
    f = tmp_path / "ok.c3d"
    C3D(_points(), ["A", "B", "C"]).write(f)
    with pytest.raises(C3DFormatError, match=r"ezc3d took more than 0 s"):
        read_isolated(f, "ezc3d", timeout=0.01)
    assert read_isolated(f, "ezc3d").xyz.shape == (60, 3, 3)  # with its normal limit it reads


def test_the_library_children_match_our_reader(tmp_path):
    f = tmp_path / "ok.c3d"
    P = _points()
    C3D(P, ["A", "B", "C"], rate=120.0).write(f)
    ours = parse_c3d(f)
    for lib in ("ezc3d", "c3d"):
        other = read_isolated(f, lib)
        assert other.reader == lib and other.rate == 120.0 and other.first_frame == ours.first_frame
        np.testing.assert_array_equal(other.residuals < 0, ours.residuals < 0)
        ok = ours.residuals >= 0
        np.testing.assert_array_equal(other.xyz[ok], ours.xyz[ok])


def test_random_damage_never_escapes_as_a_traceback(tmp_path):
    """Bytes of the header and the parameter section overwritten at random (seeded): every case
    reads or raises MocapReadError, in this process (our reader has no native code)."""
    raw = C3D(_points(T=30), ["A", "B", "C"], extra=[chars("SUBJECTS", "NAMES", ["Bob"])]).to_bytes()
    rng = np.random.default_rng(7)
    f = tmp_path / "damaged.c3d"
    outcomes = {"read": 0, "refused": 0}
    for _ in range(300):
        b = bytearray(raw)
        for at in rng.integers(0, 512 + 512, size=rng.integers(1, 4)):
            b[at] = rng.integers(0, 256)
        f.write_bytes(bytes(b))
        try:
            parse_c3d(f)
            m = read_c3d(f, reader="touche")
            assert m.positions.shape[0] == m.n_frames
            outcomes["read"] += 1
        except MocapReadError as e:
            assert "\n" not in str(e)
            outcomes["refused"] += 1
        except C3DFormatError:
            outcomes["refused"] += 1
    assert outcomes["read"] > 0 and outcomes["refused"] > 0


def test_damaged_point_words_read_and_clean_without_warnings(tmp_path):
    """A signalling NaN and a 1e38 in the coordinates, 1e38 and NaN in the fourth words: no
    RuntimeWarning (warnings are errors here) and no overflow downstream; the 1e38 sample
    becomes a gap that cleaning reports."""
    P = _points(T=60)
    data = bytearray(C3D(P, ["A", "B", "C"]).to_bytes())
    at = (struct.unpack_from("<H", data, 16)[0] - 1) * 512
    word = lambda t, m, k: at + 4 * (4 * (3 * t + m) + k)  # noqa: E731
    data[word(10, 0, 0) : word(10, 0, 0) + 4] = b"\x00\x00\xa0\x7f"  # signalling NaN in X
    struct.pack_into("<f", data, word(20, 1, 1), 3.4e38)  # a coordinate no room holds
    struct.pack_into("<f", data, word(30, 2, 3), 3.4e38)  # a residual word beyond any integer
    struct.pack_into("<f", data, word(31, 2, 3), float("nan"))
    f = tmp_path / "damaged.c3d"
    f.write_bytes(bytes(data))
    m = read_c3d(f)
    assert m.missing[30:32, 2].all() and not m.missing[20, 1]
    cleaned, report = clean(m, {"target_rate": None, "lowpass_hz": None, "spikes": False})
    assert report["units"]["out_of_range"] == 1
    assert any(g["start"] == 20 for g in report["markers"]["B"]["gap_fills"])
    assert np.nanmax(np.abs(cleaned.positions)) < 10.0


@pytest.mark.parametrize("rate", [0.0, -5.0])
def test_a_rate_of_zero_read_by_a_fallback_library_gives_one_line(tmp_path, rate):
    """Our reader refuses the rate and hands over to ezc3d, which reads it as given."""
    f = tmp_path / "rate.c3d"
    C3D(_points(T=20), ["A", "B", "C"], rate=rate).write(f)
    with pytest.raises(MocapReadError) as e:
        read_c3d(f)
    assert "point rate" in _one_line(e, f)
