"""The cleaning pipeline recovers known ground truth on small synthetic marker sets."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from collector.mocap.clean import CleanConfig, CleaningError, clean, format_report, lowpass, resample_rotations
from collector.mocap.markers import Markers

RATE = 100.0
NONE = {"spikes": False, "swaps": False, "lowpass_hz": None, "target_rate": None, "up_axis": "Y", "units": "m"}


def smooth(T: int = 400, M: int = 3, seed: int = 0) -> np.ndarray:
    """(T, M, 3) smooth trajectories in metres: sums of slow sinusoids."""
    rng = np.random.default_rng(seed)
    t = np.arange(T)[:, None, None] / RATE
    out = np.zeros((T, M, 3))
    for _ in range(3):
        f = rng.uniform(0.3, 1.5, size=(1, M, 3))
        out += rng.uniform(0.05, 0.2, size=(1, M, 3)) * np.sin(2 * np.pi * f * t + rng.uniform(0, 6, size=(1, M, 3)))
    return out + np.array([0.0, 1.0, 0.0])


def rigid_body(T: int = 400, seed: int = 1) -> np.ndarray:
    """(T, 4, 3) four markers of one rigid segment turning and moving."""
    rng = np.random.default_rng(seed)
    local = np.array([[0.0, 0.0, 0.0], [0.12, 0.0, 0.0], [0.0, 0.09, 0.02], [0.03, 0.04, 0.1]])
    t = np.arange(T) / RATE
    f = rng.uniform(0.5, 1.5, size=3)
    rot = Rotation.from_rotvec(np.column_stack([0.8 * np.sin(f[0] * t), 0.6 * np.sin(f[1] * t + 1), f[2] * t]))
    centre = np.column_stack([0.3 * np.sin(t), 1.0 + 0.2 * np.cos(0.5 * t), 0.1 * t])
    return np.stack([rot.apply(p) + centre for p in local], axis=1)


def markers(P: np.ndarray, labels=None, units="m") -> Markers:
    labels = labels or [f"M{i}" for i in range(P.shape[1])]
    return Markers(positions=P, labels=tuple(labels), rate=RATE, units=units)


def test_spline_fill_beats_linear_on_smooth_gaps():
    truth = smooth(T=1000, M=3)
    P = truth + np.random.default_rng(1).normal(0, 0.0004, truth.shape)  # 0.4 mm noise
    gaps = [(m, s) for m in range(3) for s in range(60, 940, 90)]
    for m, s in gaps:
        P[s : s + 8, m] = np.nan
    out, rep = clean(markers(P), {**NONE, "fill": ["spline"]})
    err, err_lin = [], []
    for m, s in gaps:
        err.append(out.positions[s : s + 8, m] - truth[s : s + 8, m])
        w = (np.arange(s, s + 8) - (s - 1))[:, None] / 9
        err_lin.append(P[s - 1, m] * (1 - w) + P[s + 8, m] * w - truth[s : s + 8, m])
    rmse = np.sqrt(np.mean(np.sum(np.concatenate(err) ** 2, axis=-1)))
    rmse_lin = np.sqrt(np.mean(np.sum(np.concatenate(err_lin) ** 2, axis=-1)))
    assert rmse < 0.0015 and rmse < rmse_lin / 2, (rmse, rmse_lin)
    assert rep["markers"]["M0"]["filled"]["spline"] == 8 * 10
    assert rep["markers"]["M0"]["gaps"] == 10 and rep["markers"]["M0"]["longest_gap"] == 8
    assert rep["markers"]["M0"]["fills"][0] == [60, 68, "spline"]
    assert rep["summary"]["missing_after"] == 0
    assert out.residuals[63, 0] == 0.0  # interpolated, as C3D says it
    q = truth.copy()
    q[200:208, 0] = np.nan
    quintic, _ = clean(markers(q), {**NONE, "fill": ["spline"], "spline_kind": "quintic"})
    assert np.abs(quintic.positions[200:208, 0] - truth[200:208, 0]).max() < 1e-4  # noise-free: interpolation is exact


def test_spline_needs_context_nexus_rule():
    truth = smooth()
    P = truth.copy()
    P[100:108, 0] = np.nan
    P[97, 0] = np.nan
    P[95, 0] = np.nan  # only 2 valid frames right before the gap within reach... still 5 nearest
    P[:94, 0] = np.nan  # nothing further back: fewer than 5 valid frames on the left
    out, rep = clean(markers(P), {**NONE, "fill": ["spline"]})
    assert rep["markers"]["M0"]["filled"]["spline"] == 0 or np.isnan(out.positions[100:108, 0]).all()
    assert [100, 108] in rep["markers"]["M0"]["gaps_left"]


def test_rigid_fill_is_exact_on_a_rigid_cluster():
    truth = rigid_body()
    P = truth.copy()
    P[120:220, 2] = np.nan  # far too long for the spline
    P[0:15, 3] = np.nan  # at the start: no frame before, one reference after
    out, rep = clean(markers(P), {**NONE, "clusters": [["M0", "M1", "M2", "M3"]]})
    assert np.abs(out.positions - truth).max() < 1e-9
    assert rep["markers"]["M2"]["filled"]["rigid"] == 100
    assert rep["markers"]["M3"]["filled"]["rigid"] == 15
    assert rep["summary"]["filled_rigid"] == 115


def test_clusters_found_from_rigid_distances():
    body = rigid_body()
    other = smooth(M=2, seed=5)
    P = np.concatenate([body, other], axis=1)
    _, rep = clean(markers(P), {**NONE, "fill": []})
    assert rep["clusters"] == [["M0", "M1", "M2", "M3"]]


def test_pattern_fill_from_a_donor():
    truth = smooth(M=2)
    truth[:, 1] = truth[:, 0] + np.array([0.05, -0.02, 0.01])  # moves with M0
    P = truth.copy()
    P[150:230, 1] = np.nan
    out, rep = clean(markers(P), {**NONE, "fill": ["pattern"], "donors": {"M1": "M0"}, "pattern_max_gap": 100})
    assert np.abs(out.positions[150:230, 1] - truth[150:230, 1]).max() < 1e-9
    assert rep["markers"]["M1"]["filled"]["pattern"] == 80
    _, rep = clean(markers(P), {**NONE, "fill": ["pattern"], "donors": {"M1": "M0"}})  # default: up to 50 frames
    assert rep["markers"]["M1"]["gaps_left"] == [[150, 230]]


def test_long_gaps_left_and_reported():
    truth = smooth(M=2)
    P = truth.copy()
    P[100:260, 1] = np.nan
    out, rep = clean(markers(P), NONE)
    assert np.isnan(out.positions[100:260, 1]).all()
    assert rep["markers"]["M1"]["gaps_left"] == [[100, 260]]
    assert rep["markers"]["M1"]["missing_after"] == 160
    assert rep["summary"]["gaps_left"] == 1
    assert (out.residuals[100:260, 1] < 0).all()
    assert "left missing 160" in format_report(rep)


def test_spikes_found_and_fixed():
    truth = smooth(M=3)
    P = truth.copy()
    spikes = [(50, 0, 0.08), (210, 1, 0.05), (211, 1, 0.05), (300, 2, 0.12)]
    for t, m, a in spikes:
        P[t, m] += np.array([a, -a, a / 2])
    out, rep = clean(markers(P), {**NONE, "spikes": True})
    assert rep["markers"]["M0"]["spikes"] == [50]
    assert rep["markers"]["M1"]["spikes"] == [210, 211]
    assert rep["markers"]["M2"]["spikes"] == [300]
    assert rep["summary"]["spikes_found"] == 4 and rep["summary"]["spikes_fixed"] == 4
    assert np.abs(out.positions - truth).max() < 2e-4


def test_no_spikes_in_clean_fast_motion():
    t = np.arange(300) / RATE
    P = np.zeros((300, 1, 3))
    P[:, 0, 0] = 0.8 * np.sin(2 * np.pi * 2.5 * t)  # 12.6 m/s peak, 197 m/s^2 peak
    P += np.random.default_rng(0).normal(0, 0.0005, P.shape)
    _, rep = clean(markers(P), {**NONE, "spikes": True})
    assert rep["summary"]["spikes_found"] == 0


def test_label_swaps_found_and_fixed():
    truth = rigid_body()
    P = truth.copy()
    P[100:130, [1, 3]] = truth[100:130, [3, 1]]
    P[250:260, [0, 2]] = truth[250:260, [2, 0]]
    out, rep = clean(markers(P), {**NONE, "swaps": True})
    found = [(s["a"], s["b"], s["start"], s["stop"]) for s in rep["swaps"]]
    assert found == [("M1", "M3", 100, 130), ("M0", "M2", 250, 260)]
    assert np.abs(out.positions - truth).max() < 1e-12
    assert rep["markers"]["M1"]["swaps"] == [[100, 130, "M3"]]
    assert rep["summary"]["swaps_found"] == 2


def test_swap_between_two_clusters():
    a = rigid_body(seed=1)
    b = rigid_body(seed=2) + np.array([0.5, 0.0, 0.0])
    truth = np.concatenate([a, b], axis=1)
    P = truth.copy()
    P[60:90, [0, 5]] = truth[60:90, [5, 0]]
    out, rep = clean(
        markers(P), {**NONE, "swaps": True, "clusters": [["M0", "M1", "M2", "M3"], ["M4", "M5", "M6", "M7"]]}
    )
    assert [(s["a"], s["b"], s["start"], s["stop"]) for s in rep["swaps"]] == [("M0", "M5", 60, 90)]
    assert np.abs(out.positions - truth).max() < 1e-12


def test_butterworth_is_zero_lag_and_total_order():
    t = np.arange(1000) / RATE
    slow = np.sin(2 * np.pi * 1.0 * t)
    P = np.zeros((1000, 1, 3))
    P[:, 0, 0] = slow + 0.3 * np.sin(2 * np.pi * 35.0 * t)
    lowpass(P, RATE, 6.0, 4)
    mid = slice(100, 900)
    assert np.abs(P[mid, 0, 0] - slow[mid]).max() < 0.01  # no lag, fast part gone
    lags = np.arange(-10, 11)
    xc = [np.dot(np.roll(P[:, 0, 0], k)[mid], slow[mid]) for k in lags]
    assert lags[int(np.argmax(xc))] == 0
    # the whole two-pass filter is -3 dB at the cutoff
    Q = np.zeros((2000, 1, 3))
    Q[:, 0, 0] = np.sin(2 * np.pi * 6.0 * np.arange(2000) / RATE)
    lowpass(Q, RATE, 6.0, 4)
    gain = np.abs(Q[300:1700, 0, 0]).max()
    assert gain == pytest.approx(2**-0.5, abs=0.03)
    with pytest.raises(CleaningError, match="even"):
        CleanConfig(filter_order=3)


def test_units_and_axes_to_metres_y_up():
    P = np.array([[[1000.0, 2000.0, 3000.0]]]).repeat(20, axis=0)
    out, rep = clean(markers(P, units="mm"), {"spikes": False, "swaps": False, "lowpass_hz": None, "target_rate": None})
    assert out.units == "m"
    assert np.allclose(out.positions[0, 0], [1.0, 3.0, -2.0])
    assert rep["units"]["from"] == "mm"


def test_residual_word_decides_gaps_not_zero_xyz():
    P = smooth(M=2, T=100)
    P[10, 0] = 0.0  # a real point at the origin (residual >= 0): kept
    res = np.zeros(P.shape[:2])
    res[40:45, 1] = -1.0  # missing by residual, whatever XYZ holds
    m = Markers(positions=P, labels=("A", "B"), rate=RATE, units="m", residuals=res)
    out, rep = clean(m, {**NONE, "fill": []})
    assert np.allclose(out.positions[10, 0], 0.0)
    assert np.isnan(out.positions[40:45, 1]).all()
    assert rep["markers"]["B"]["gaps"] == 1


def test_labels_normalised():
    P = smooth(M=4, T=50)
    m = markers(P, labels=[" Daphnee:LASI ", "*12", "Daphnee:R ASI", "Daphnee:LASI"])
    out, rep = clean(m, {**NONE, "rename": {"R_ASI": "RASI"}})
    assert out.labels == ("Daphnee:LASI", "Daphnee:RASI", "Daphnee:LASI_2")
    assert rep["labels"]["dropped"] == ["*12"]
    out2, _ = clean(m, {**NONE, "strip_subject": True, "drop_unlabelled": False})
    assert out2.labels[0] == "LASI" and "*12" in out2.labels


def test_resampling_to_30_fps_and_slerp():
    truth = smooth(T=301, M=2)
    out, rep = clean(markers(truth), {**NONE, "target_rate": 30.0})
    assert out.rate == 30.0 and out.n_frames == 91
    t_out = np.arange(91) / 30.0
    ref = smooth(T=301, M=2)[np.rint(t_out * RATE).astype(int)]
    exact = np.rint(t_out * RATE) == t_out * RATE
    assert np.abs(out.positions[exact] - ref[exact]).max() < 1e-9
    assert rep["resample"] == {
        "rate_in": 100.0,
        "rate_out": 30.0,
        "frames_in": 301,
        "frames_out": 91,
        "upsampled": False,
    }
    q = Rotation.from_rotvec(np.outer(np.arange(11) / 10.0, [0, 0, 1.0])).as_quat()
    q2 = resample_rotations(q, 10.0, 20.0)
    assert np.allclose(Rotation.from_quat(q2).magnitude(), np.arange(21) / 20.0)


def test_config_from_json_and_toml(tmp_path):
    j = tmp_path / "c.json"
    j.write_text(json.dumps({"spline_max_gap": 20, "fill": ["rigid"]}))
    assert CleanConfig.from_file(j).spline_max_gap == 20
    t = tmp_path / "c.toml"
    t.write_text('[clean]\nlowpass_hz = 8.0\nup_axis = "Y"\n')
    c = CleanConfig.from_file(t)
    assert c.lowpass_hz == 8.0 and c.up_axis == "Y"
    (tmp_path / "bad.json").write_text('{"splinemaxgap": 3}')
    with pytest.raises(CleaningError, match="unknown option 'splinemaxgap'"):
        CleanConfig.from_file(tmp_path / "bad.json")
    with pytest.raises(CleaningError, match="method"):
        CleanConfig(fill=("cubic",))


def test_report_is_json_and_summarised():
    P = rigid_body()
    P[50:60, 1] = np.nan
    _, rep = clean(markers(P))
    text = json.dumps(rep)
    assert json.loads(text)["summary"]["gaps"] == 1
    for key in (
        "gaps",
        "longest_gap",
        "filled_spline",
        "filled_rigid",
        "filled_pattern",
        "spikes_found",
        "swaps_found",
        "missing_after",
    ):
        assert isinstance(rep["summary"][key], int)
    assert rep["steps"] == ["units", "labels", "swaps", "spikes", "gaps", "filter", "resample"]


def test_two_marker_fill_along_a_blade():
    """Two donors carry a marker near their line exactly while the blade swings without rolling."""
    T = 300
    t = np.arange(T) / RATE
    local = np.array([[0.0, 0.0, 0.0], [0.0, 0.01, 0.55], [0.0, 0.0, 1.0]])  # hilt, middle, tip
    swing = Rotation.from_rotvec(np.column_stack([1.2 * np.sin(2 * t), np.zeros(T), np.zeros(T)]))  # about X, no roll
    truth = np.stack([swing.apply(p) + np.array([0.0, 1.2, 0.3]) for p in local], axis=1)
    P = truth.copy()
    P[100:200, 2] = np.nan  # the tip, for a second
    out, rep = clean(markers(P), {**NONE, "clusters": [["M0", "M1", "M2"]], "fill": ["two_markers"]})
    assert rep["markers"]["M2"]["filled"]["two_markers"] == 100
    assert np.abs(out.positions[100:200, 2] - truth[100:200, 2]).max() < 1e-9
    assert rep["summary"]["filled_two_markers"] == 100


def test_rigid_fill_from_partners_outside_the_cluster():
    """A marker whose given cluster is too small is carried by markers rigid with it anyway."""
    truth = rigid_body()
    P = truth.copy()
    P[150:260, 1] = np.nan
    cfg = {**NONE, "clusters": [["M0", "M1"], ["M2", "M3"]], "fill": ["rigid"]}
    out, rep = clean(markers(P), cfg)
    assert rep["markers"]["M1"]["filled"]["rigid"] == 110
    (fill,) = rep["markers"]["M1"]["gap_fills"]
    assert sorted(fill["donors"]) == ["M0", "M2", "M3"]
    assert np.abs(out.positions[150:260, 1] - truth[150:260, 1]).max() < 1e-9
    _, rep = clean(markers(P), {**cfg, "rigid_partners": False})
    assert rep["markers"]["M1"]["gaps_left"] == [[150, 260]]


def two_bodies(T: int = 600, noise: float = 0.0, seed: int = 3) -> np.ndarray:
    """(T, 8, 3): two rigid bodies turning independently, 0.4 m apart."""
    a = rigid_body(T, seed=seed)
    b = rigid_body(T, seed=seed + 1) + np.array([0.4, 0.0, 0.0])
    P = np.concatenate([a, b], axis=1)
    return P + np.random.default_rng(seed).normal(0.0, noise, P.shape)


def test_donors_are_chosen_per_gap_and_reported():
    truth = two_bodies(noise=0.0003)
    P = truth.copy()
    P[200:240, 5] = np.nan  # a marker of the second body, 40 frames
    out, rep = clean(markers(P), {**NONE, "fill": ["rigid", "pattern", "spline"]})
    (fill,) = rep["markers"]["M5"]["gap_fills"]
    assert fill["method"] == "rigid" and sorted(fill["donors"]) == ["M4", "M6", "M7"]
    assert fill["trials"] >= 2 and fill["trial_frames"] == 40
    err = np.sqrt(np.mean(np.sum((out.positions[200:240, 5] - truth[200:240, 5]) ** 2, axis=-1)))
    assert err < 0.002 and fill["expected_error_m"] < 0.002  # the estimate is of the same order
    assert fill["linear_error_m"] > 3 * fill["expected_error_m"]
    assert set(fill["candidates"]) == {"rigid", "pattern"}  # 40 frames: too long for the spline
    assert rep["markers"]["M5"]["fills"] == [[200, 240, "rigid"]]


def test_gaps_without_donors_stay_open_with_a_reason():
    truth = smooth(T=400, M=2)  # two independent markers: nothing carries either
    P = truth.copy()
    P[100:160, 0] = np.nan
    P[300:305, 0] = np.nan
    out, rep = clean(markers(P), {**NONE, "fill": ["rigid", "spline"]})
    long_gap, short_gap = rep["markers"]["M0"]["gap_fills"]
    assert long_gap["method"] is None and "no donors" in long_gap["reason"]
    assert np.isnan(out.positions[100:160, 0]).all()
    assert short_gap["method"] == "spline" and short_gap["expected_error_m"] < 0.001
    assert not np.isnan(out.positions[300:305, 0]).any()
