"""Nexus CSV reader: the real Vicon export against its C3D, and small exports written here."""

from __future__ import annotations

import numpy as np
import pytest

from collector.mocap.c3d import MocapReadError, read_c3d
from collector.mocap.nexus_csv import read_nexus_csv


def test_vicon_csv_matches_its_c3d(shared_data):
    a = read_c3d(shared_data / "vicon-nexus" / "Vicon.c3d")
    b = read_nexus_csv(shared_data / "vicon-nexus" / "Vicon-trajectories.csv")
    assert a.labels == b.labels and a.subjects == b.subjects
    assert (a.rate, a.first_frame, a.units) == (b.rate, b.first_frame, b.units)
    np.testing.assert_array_equal(a.missing, b.missing)
    ok = ~a.missing
    x, d = np.abs(a.positions[ok]), np.abs(a.positions[ok] - b.positions[ok])
    # the CSV prints 6 significant digits: within 1e-3 mm below 1 m, within the last printed
    # digit (plus float32 storage of the C3D) above
    assert d[x < 1000].max() < 1e-3
    last_digit = 0.5 * 10.0 ** (np.floor(np.log10(np.maximum(x, 1e-9))) - 5)
    assert np.all(d <= last_digit + x * 1.2e-7 + 1e-9)


HEADER = "Frame,Sub Frame,X,Y,Z,X,Y,Z"


def _write(tmp_path, text: str):
    p = tmp_path / "t.csv"
    p.write_text(text)
    return p


def test_sections_found_by_name_units_gaps_and_cropped_frames(tmp_path):
    text = (
        "Model Outputs\n120\n,,S:LKneeAngles,,\n" + "Frame,Sub Frame,X,Y,Z\n,,deg,deg,deg\n"
        "11,0,1,2,3\n12,0,4,5,6\n\n"
        "Trajectories\n120\n,,S:A,,,S:B,,\n" + HEADER + "\n,,m,m,m,m,m,m\n"
        "11,0,1,2,3,4,5,6\n"
        "12,0,1.5,2.5,3.5,,,\n"
        "14,0,2,3,4,7,8,9\n"
    )
    m = read_nexus_csv(_write(tmp_path, text))
    assert m.labels == ("S:A", "S:B") and m.units == "m" and m.rate == 120.0
    assert m.first_frame == 11 and m.n_frames == 4  # frames 11..14, frame 13 absent
    assert m.missing[1, 1] and m.missing[2].all() and not m.missing[3].any()
    np.testing.assert_allclose(m.positions[3, 1], [7, 8, 9])
    np.testing.assert_allclose(m.model_outputs["S:LKneeAngles"][:2], [[1, 2, 3], [4, 5, 6]])
    assert np.isnan(m.model_outputs["S:LKneeAngles"][2:]).all()
    assert m.model_output_types["S:LKneeAngles"] == "angles"


def test_sub_frames(tmp_path):
    text = "Trajectories\n200\n,,A,,\nFrame,Sub Frame,X,Y,Z\n,,mm,mm,mm\n1,0,0,0,0\n1,1,1,1,1\n2,0,2,2,2\n2,1,3,3,3\n"
    m = read_nexus_csv(_write(tmp_path, text))
    assert m.meta["subframes"] == 2 and m.n_frames == 4
    np.testing.assert_allclose(m.positions[:, 0, 0], [0, 1, 2, 3])


def test_missing_section_and_bad_cells_are_clear(tmp_path):
    with pytest.raises(MocapReadError, match="no 'Trajectories' section"):
        read_nexus_csv(_write(tmp_path, "Devices\n1000\n,,Force,,\nFrame,Sub Frame,X,Y,Z\n,,N,N,N\n1,0,1,2,3\n"))
    with pytest.raises(MocapReadError, match="is not a number"):
        read_nexus_csv(_write(tmp_path, "Trajectories\n100\n,,A,,\nFrame,Sub Frame,X,Y,Z\n,,mm,mm,mm\n1,0,1,x,3\n"))
    with pytest.raises(MocapReadError, match="units"):
        read_nexus_csv(_write(tmp_path, "Trajectories\n100\n,,A,,\nFrame,Sub Frame,X,Y,Z\n,,ft,ft,ft\n1,0,1,2,3\n"))
