"""C3D reader and writer: real third-party files and files written here with ezc3d."""

from __future__ import annotations

import numpy as np
import pytest

from collector.mocap.c3d import MocapReadError, read_c3d, write_c3d
from collector.mocap.markers import Markers

ENCODINGS = ["pc_real.c3d", "pc_int.c3d", "Dec_real.c3d", "DEC_INT.C3D", "sgi_real.c3d", "sgi_int.c3d"]


def _markers(T: int, labels, seed: int = 0, **kw) -> Markers:
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(T, len(labels), 3)) * 300.0
    return Markers(p, tuple(labels), rate=kw.pop("rate", 100.0), **kw)


def test_every_encoding_reads_to_the_same_data(shared_data):
    folder = shared_data / "c3d-encodings"
    ref = read_c3d(folder / "pc_real.c3d")
    assert ref.positions.shape == (89, 36, 3) and ref.rate == 50.0 and ref.units == "mm"
    for name in ENCODINGS[1:]:
        m = read_c3d(folder / name)
        assert m.labels == ref.labels
        assert m.first_frame == ref.first_frame
        np.testing.assert_array_equal(m.missing, ref.missing)
        # float files are bit-identical; integer storage is quantised to one POINT:SCALE step
        tol = 1e-9 if "real" in name.lower() else abs(0.2811819) + 1e-6
        assert np.nanmax(np.abs(m.positions - ref.positions)) <= tol, name
        np.testing.assert_allclose(m.residuals, ref.residuals, atol=0.29)
    assert read_c3d(folder / "sgi_real.c3d").meta["reader"] == "touche"  # ezc3d refuses MIPS; we do not
    assert read_c3d(folder / "sgi_real.c3d").meta["processor"] == "mips"
    assert read_c3d(folder / "DEC_INT.C3D").meta["processor"] == "dec"


def test_broken_parameter_section_is_one_clear_line(shared_data):
    path = shared_data / "c3d-broken" / "bad_parameter_section.c3d"
    with pytest.raises(MocapReadError) as e:
        read_c3d(path)
    msg = str(e.value)
    assert "\n" not in msg and str(path) in msg and "cannot read" in msg


def test_vicon_file_subjects_and_gaps(shared_data):
    m = read_c3d(shared_data / "vicon-nexus" / "Vicon.c3d")
    assert m.positions.shape == (580, 51, 3) and m.rate == 100.0
    assert set(m.subjects) == {"boite", "Daphnee"}
    assert m.first_frame == 1
    assert int(m.missing.any(axis=0).sum()) == 13  # 13 markers with gaps (README)
    assert np.all(m.residuals[m.missing] < 0)


def test_plug_in_gait_model_outputs_are_kept_apart(shared_data):
    m = read_c3d(shared_data / "vicon-pig" / "PiG_Calibration-FlatFoot-Full.c3d")
    kinds = list(m.model_output_types.values())
    assert kinds.count("angles") == 26 and kinds.count("bones") == 19 * 4 and len(kinds) == 102
    assert "LKneeAngles" in m.model_outputs and "LKneeAngles" not in m.labels
    assert m.model_output_types["LFEO"] == "bones" and "LFEO" not in m.labels
    assert "LASI" in m.labels and m.n_markers == 35
    assert m.model_outputs["LKneeAngles"].shape == (m.n_frames, 3)
    one = read_c3d(shared_data / "vicon-pig" / "PiG_Calibration-FlatFoot-One.c3d")
    assert one.n_frames == 1
    hole = read_c3d(shared_data / "vicon-pig" / "PiG_Calibration-FlatFoot-Hole.c3d")
    assert 0.05 < hole.missing.mean() < 0.9


def test_rotation_group_is_read(shared_data):
    m = read_c3d(shared_data / "tracked-devices" / "C3DRotationExample.c3d")
    assert m.n_markers == 0
    assert m.meta["rotations"].shape == (340, 21, 4, 4)
    assert "head_4X4" in m.meta["rotation_labels"] and m.meta["rotation_rate"] == 85.0


def test_gaps_come_from_the_residual_not_from_zero(tmp_path):
    m = _markers(20, ["a", "b", "c"])
    pos = m.positions.copy()
    res = np.ones((20, 3))
    pos[4, 0] = 0.0  # a real sample at the origin: residual 0 (interpolated) is valid
    res[4, 0] = 0.0
    res[7, 1] = -1.0  # a gap
    pos[7, 1] = np.nan
    write_c3d(m.replace(positions=pos, residuals=res), tmp_path / "g.c3d")
    r = read_c3d(tmp_path / "g.c3d")
    assert not r.missing[4, 0] and np.allclose(r.positions[4, 0], 0.0)
    assert r.missing[7, 1] and r.missing.sum() == 1
    assert r.residuals[4, 0] == 0.0 and r.residuals[7, 1] < 0


def test_more_than_255_labels_continue_in_labels2(tmp_path):
    labels = [f"S:m{i:03d}" for i in range(300)]
    m = _markers(4, labels)
    write_c3d(m, tmp_path / "many.c3d")
    r = read_c3d(tmp_path / "many.c3d")
    assert r.labels == tuple(labels)
    np.testing.assert_allclose(r.positions, m.positions, atol=1e-3)


def test_more_than_65535_frames(tmp_path):
    T = 70_000
    m = _markers(T, ["a", "b"], rate=200.0, first_frame=5)
    pos = m.positions.copy()
    pos[:, 0, 0] = np.arange(T)  # frame index in X to check the order
    pos[66_000:66_010, 1] = np.nan  # a gap beyond what ezc3d reads
    write_c3d(m.replace(positions=pos, residuals=np.where(np.isnan(pos).any(2), -1.0, 2.0)), tmp_path / "long.c3d")
    r = read_c3d(tmp_path / "long.c3d")
    assert r.n_frames == T and r.first_frame == 5
    np.testing.assert_allclose(r.positions[:, 0, 0], np.arange(T), atol=1e-2)
    assert r.missing[66_000:66_010, 1].all() and r.missing.sum() == 10
    np.testing.assert_allclose(r.residuals[-1], r.residuals[0])


def test_writer_round_trip_with_model_outputs(tmp_path):
    m = _markers(50, ["Daphnee:LASI", "Daphnee:RASI"], units="mm", first_frame=12,
                 model_outputs={"LKneeAngles": np.ones((50, 3))}, model_output_types={"LKneeAngles": "angles"})
    write_c3d(m, tmp_path / "rt.c3d")
    r = read_c3d(tmp_path / "rt.c3d")
    assert r.labels == m.labels and r.subjects == ("Daphnee", "Daphnee") and r.first_frame == 12
    np.testing.assert_allclose(r.positions, m.positions, atol=1e-3)
    assert r.model_output_types == {"LKneeAngles": "angles"}
    np.testing.assert_allclose(r.model_outputs["LKneeAngles"], 1.0)


def test_not_a_c3d_file(tmp_path):
    bad = tmp_path / "x.c3d"
    bad.write_bytes(b"hello world" * 100)
    with pytest.raises(MocapReadError, match="not a C3D file"):
        read_c3d(bad)
    short = tmp_path / "y.c3d"
    short.write_bytes(b"\x02\x50")
    with pytest.raises(MocapReadError):
        read_c3d(short)


def _isolated(path, lib):
    from collector.mocap.c3d_format import C3DFormatError
    from collector.mocap.c3d_isolated import read_isolated

    try:
        return read_isolated(path, lib)
    except C3DFormatError as e:
        return e.problem


@pytest.mark.slow
def test_our_reader_agrees_with_ezc3d_and_the_c3d_package(shared_data):
    """Every real C3D through our reader, ezc3d and the c3d package (both in a child process):
    the same labels, rate, first frame, gaps and coordinates wherever a library reads it, and
    the libraries' known refusals and disagreements (docs/mocap-import.md)."""
    from collector.mocap.c3d_format import parse_c3d

    files = sorted(p for p in shared_data.rglob("*") if p.suffix.lower() == ".c3d" and "broken" not in p.parts[-2])
    refusals = {}
    for path in files:
        ours = parse_c3d(path)
        for lib in ("ezc3d", "c3d"):
            other = _isolated(path, lib)
            if isinstance(other, str):
                refusals[(path.name, lib)] = other
                continue
            assert other.xyz.shape == ours.xyz.shape and other.rate == ours.rate, (path.name, lib)
            assert other.first_frame == ours.first_frame, (path.name, lib)
            assert other.params["POINT"].get("LABELS") == ours.params["POINT"].get("LABELS") or not ours.xyz.shape[1]
            np.testing.assert_array_equal(other.residuals < 0, ours.residuals < 0, err_msg=f"{path.name} {lib}")
            ok = ours.residuals >= 0
            # the c3d package scales integer storage in float32: 1.2e-4 mm at these magnitudes
            tol = 0.0 if lib == "ezc3d" or ours.storage == "float" else 2e-4
            assert np.abs(other.xyz[ok] - ours.xyz[ok]).max(initial=0.0) <= tol, (path.name, lib)
            if ours.rotations is not None:
                np.testing.assert_array_equal(other.rotations, ours.rotations)
    assert set(refusals) == {
        ("sgi_int.c3d", "ezc3d"), ("sgi_real.c3d", "ezc3d"),  # ezc3d: MIPS not supported
        ("PiG_Calibration-FlatFoot-Full.c3d", "c3d"), ("PiG_Calibration-FlatFoot-Hole.c3d", "c3d"),
        ("PiG_Calibration-FlatFoot-One.c3d", "c3d"),  # duplicate PROCESSING parameters
        ("C3DRotationExample.c3d", "c3d"),
    }
    assert "MIPS" in refusals[("sgi_int.c3d", "ezc3d")] and "BODYMASS" in refusals[("PiG_Calibration-FlatFoot-Full.c3d", "c3d")]
    # Plug-in Gait writes its PROCESSING group twice: the computed subject measurements first,
    # the session's defaults after. We keep the first; ezc3d keeps the last.
    pig = shared_data / "vicon-pig" / "PiG_Calibration-FlatFoot-Full.c3d"
    assert parse_c3d(pig).params["PROCESSING"]["INTERASISDISTANCE"][0] == pytest.approx(199.902, abs=1e-3)
    assert _isolated(pig, "ezc3d").params["PROCESSING"]["INTERASISDISTANCE"][0] == 0.0
