"""The N-times pipeline and ``touche augment``: provenance, splits, determinism, config, errors."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from augment import (
    AugmentConfigError,
    apply_params,
    augment_file,
    augment_stream,
    copy_name,
    default_config,
    load_config,
    perturb,
)
from augment.testing import random_stream
from studio.cli import main
from studio.commands.info import format_summary
from tests.augment.strategies import snapshot, streams, unchanged
from touche.data import Dataset, DatasetError

ARRAYS = ("t", "head", "left", "right", "tracked", "button", "label", "progress", "segments")


def write(path, streams_, splits=None):
    with Dataset.create(path, "gestures", overwrite=True) as ds:
        for s in streams_:
            ds.write_stream(s)
        for k, v in (splits or {}).items():
            ds.set_split(k, v)
    return path


def make_streams(n=4, frames=240):
    return [random_stream(np.random.default_rng(i), frames, 4, name=f"take{i}") for i in range(n)]


def same_stream(a, b):
    return all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ARRAYS) and a.augment == b.augment


# --- one stream --------------------------------------------------------------------------
@settings(max_examples=25, deadline=None)
@given(streams(), st.integers(0, 2**31), st.integers(1, 9))
def test_a_copy_keeps_labels_true_and_records_its_provenance(s, seed, index):
    snap = snapshot(s)
    c = augment_stream(s, index, seed=seed)
    assert unchanged(s, snap)
    assert c.problems() == []
    assert c.name == copy_name(s.name, index) and c.augmented_from == s.name and c.source == "augment"
    assert list(c.segments["label"]) == list(s.segments["label"])
    assert c.augment["seed"] == seed and c.augment["copy"] == index
    json.dumps(c.augment)  # JSON-able
    # the recorded parameters turn the original into this very copy
    again = apply_params(s, c.augment)
    assert all(np.array_equal(getattr(again, k), getattr(c, k)) for k in ARRAYS)
    # the same seed gives the same copy; another seed another one
    assert same_stream(augment_stream(s, index, seed=seed), c)
    other = augment_stream(s, index, seed=seed + 1)
    assert not np.array_equal(other.head[:1], c.head[:1]) or other.n_frames != c.n_frames


def test_disabled_perturbations_are_left_out():
    cfg = default_config()
    for key in ("speed", "trajectory", "orientation"):
        cfg[key]["enabled"] = False
    s = make_streams(1)[0]
    out, params = perturb(s, np.random.default_rng(0), cfg)
    assert set(params) == {"scale", "height"}
    assert out.n_frames == s.n_frames


# --- the file pipeline -------------------------------------------------------------------
def test_augment_file_writes_originals_and_copies_in_their_splits(tmp_path):
    originals = make_streams(4)
    src = write(tmp_path / "in.h5", originals, {"train": ["take0", "take1"], "val": ["take2"], "test": ["take3"]})
    seen = []
    report = augment_file(src, tmp_path / "out.h5", factor=3, seed=7, progress=seen.append)
    assert report["streams"] == 4 and report["copies"] == 12 and not report["splits_made"]
    assert sum(seen) == 4 * 240 * 4
    with Dataset.open(tmp_path / "out.h5") as ds:
        ds.check()
        assert len(ds) == 16
        splits = ds.splits()
        for s in ds.streams():
            if s.augmented_from:
                home = [k for k, v in splits.items() if s.augmented_from in v]
                assert [k for k, v in splits.items() if s.name in v] == home
        assert set(splits["test"]) == {"take3", *(copy_name("take3", i) for i in (1, 2, 3))}
        assert not set(splits["train"]) & set(splits["test"])
        original = ds.read_stream("take1")
        assert same_stream(original, originals[1]) and original.augmented_from is None
        summary = ds.summary()
    assert summary["provenance"] == {"originals": 4, "augmented": 12}
    text = format_summary(summary)
    assert "take2_aug03" in text and "<- take2" in text and "speed" in text  # JSON or a digest


def test_splits_are_made_when_the_input_has_none(tmp_path):
    src = write(tmp_path / "in.h5", make_streams(6, 120))
    report = augment_file(src, tmp_path / "out.h5", factor=2, seed=1)
    assert report["splits_made"]
    with Dataset.open(tmp_path / "out.h5") as ds:
        splits = ds.splits()
        for name in ds.names():
            base = name.split("_aug")[0]
            assert [k for k, v in splits.items() if name in v] == [k for k, v in splits.items() if base in v]
        assert sum(len(v) for v in splits.values()) == 18


def test_same_seed_same_file_independent_of_the_other_streams(tmp_path):
    s = make_streams(3, 150)
    a = augment_file(write(tmp_path / "a.h5", s), tmp_path / "a_out.h5", factor=2, seed=3)
    augment_file(write(tmp_path / "b.h5", s), tmp_path / "b_out.h5", factor=2, seed=3)
    augment_file(write(tmp_path / "c.h5", [s[2]]), tmp_path / "c_out.h5", factor=2, seed=3)
    augment_file(write(tmp_path / "d.h5", s), tmp_path / "d_out.h5", factor=2, seed=4)
    assert a["copies"] == 6
    with Dataset.open(tmp_path / "a_out.h5") as da, Dataset.open(tmp_path / "b_out.h5") as db, \
            Dataset.open(tmp_path / "c_out.h5") as dc, Dataset.open(tmp_path / "d_out.h5") as dd:
        assert da.names() == db.names()
        for name in da.names():
            assert same_stream(da.read_stream(name), db.read_stream(name))
        assert da.splits() == db.splits()
        # a copy depends only on (seed, name, index), not on the rest of the file
        assert same_stream(da.read_stream("take2_aug02"), dc.read_stream("take2_aug02"))
        assert not same_stream(da.read_stream("take2_aug02"), dd.read_stream("take2_aug02"))


def test_factor_zero_copies_the_originals(tmp_path):
    src = write(tmp_path / "in.h5", make_streams(2, 100))
    assert augment_file(src, tmp_path / "out.h5", factor=0)["copies"] == 0


def test_refuses_an_already_augmented_input_and_writing_over_the_input(tmp_path):
    src = write(tmp_path / "in.h5", make_streams(2, 100))
    augment_file(src, tmp_path / "out.h5", factor=1)
    with pytest.raises(DatasetError, match="already holds 2 augmented copies"):
        augment_file(tmp_path / "out.h5", tmp_path / "again.h5", factor=1)
    with pytest.raises(DatasetError, match="is the input file"):
        augment_file(src, src, factor=1)
    with pytest.raises(DatasetError, match="already exists"):
        augment_file(src, tmp_path / "out.h5", factor=1)
    assert not (tmp_path / "again.h5").exists()


def test_a_name_clash_with_a_copy_is_refused(tmp_path):
    a, b = make_streams(2, 100)
    src = write(tmp_path / "in.h5", [a, b.replace(name=copy_name(a.name, 2))])
    with pytest.raises(DatasetError, match="clash"):
        augment_file(src, tmp_path / "out.h5", factor=2)


# --- config ------------------------------------------------------------------------------
def test_defaults_are_small(tmp_path):
    cfg = default_config()
    assert cfg["speed"]["factor"] == [0.625, 1.667]  # strikes 0.6-1.6 times as long (real strikes need that range)
    assert max(abs(v) for v in cfg["height"]["offset_m"]) <= 0.1
    assert max(abs(v) for v in cfg["orientation"]["yaw_deg"]) <= 30


def test_a_config_file_overrides_some_values(tmp_path):
    (tmp_path / "c.toml").write_text("[height]\noffset_m = [0.01, 0.02]\n[speed]\nenabled = false\n")
    cfg = load_config(tmp_path / "c.toml")
    assert cfg["height"]["offset_m"] == [0.01, 0.02] and cfg["speed"]["enabled"] is False
    assert cfg["scale"] == default_config()["scale"]
    (tmp_path / "c.json").write_text(json.dumps({"scale": {"factor": [1.0, 1.0]}}))
    assert load_config(tmp_path / "c.json")["scale"]["factor"] == [1.0, 1.0]


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("[heigth]\n", "unknown section [heigth]"),
        ("[height]\noffset = [0, 1]\n", "unknown key height.offset"),
        ("[height]\noffset_m = [0.1, -0.1]\n", "low must be finite and not above high"),
        ("[height]\noffset_m = 0.1\n", "must be a range"),
        ("[speed]\nfactor = [0.0, 1.2]\n", "speed.factor must stay above 0"),
        ("[speed]\ncomponents = 2.5\n", "speed.components must be an integer"),
        ("[speed]\nenabled = 1\n", "speed.enabled must be true or false"),
        ("[speed\n", "is not valid TOML"),
    ],
)
def test_bad_configs_name_the_file_and_the_problem(tmp_path, text, problem):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(AugmentConfigError) as e:
        load_config(path)
    assert str(path) in str(e.value) and problem in str(e.value)


# --- the command line ---------------------------------------------------------------------
def test_cli_augments_and_info_shows_the_provenance(tmp_path, capsys):
    src = write(tmp_path / "in.h5", make_streams(2, 120), {"train": ["take0"], "test": ["take1"]})
    out = tmp_path / "out.h5"
    assert main(["augment", str(src), "--out", str(out), "--factor", "2", "--seed", "0"]) == 0
    captured = capsys.readouterr()
    assert "2 originals + 4 copies" in captured.out and "kept from the input" in captured.out
    assert "augment" in captured.err  # the progress bar
    assert main(["info", str(out)]) == 0
    info = capsys.readouterr().out
    assert "take1_aug02" in info and "<- take1" in info and "2 original, 4 augmented" in info
    # deterministic: the same command writes the same streams
    out2 = tmp_path / "out2.h5"
    assert main(["augment", str(src), "--out", str(out2), "--factor", "2", "--seed", "0", "--no-progress"]) == 0
    with Dataset.open(out) as a, Dataset.open(out2) as b:
        assert all(same_stream(a.read_stream(n), b.read_stream(n)) for n in a.names())


def test_cli_errors_are_one_line(tmp_path, capsys):
    src = write(tmp_path / "in.h5", make_streams(1, 60))
    (tmp_path / "bad.toml").write_text("[scale]\nfactor = [2, 1]\n")
    assert main(["augment", str(src), "--out", str(tmp_path / "o.h5"), "--config", str(tmp_path / "bad.toml")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "bad.toml" in err and "scale.factor" in err
    assert main(["augment", str(tmp_path / "missing.h5"), "--out", str(tmp_path / "o.h5")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "missing.h5: no such file" in err
    (tmp_path / "junk.h5").write_bytes(b"not hdf5")
    assert main(["augment", str(tmp_path / "junk.h5"), "--out", str(tmp_path / "o.h5")]) == 2
    assert "junk.h5: is not an HDF5 file" in capsys.readouterr().err
    for flag, value in (("--seed", "-1"), ("--factor", "-2")):
        assert main(["augment", str(src), "--out", str(tmp_path / "o.h5"), flag, value]) == 2
        assert f"{flag} must be 0 or more" in capsys.readouterr().err
    assert not (tmp_path / "o.h5").exists()


def test_describe_is_one_short_line():
    from augment import describe

    s = make_streams(1)[0]
    c = augment_stream(s, 1, seed=0)
    line = describe(c.augment)
    assert line.startswith("speed x") and "height" in line and "yaw" in line and "\n" not in line
    assert len(line) < 100
    assert describe({"seed": 0, "copy": 1}) == "no perturbation"
    assert describe({"height": {"offset_m": -0.031}}) == "height -3.1 cm"


@st.composite
def configs(draw):
    """Configs with ranges well beyond the defaults, some perturbations switched off."""
    cfg = default_config()

    def rng_(lo, hi):
        a, b = sorted(draw(st.tuples(st.floats(lo, hi), st.floats(lo, hi))))
        return [a, b]

    # rates stay below 2 e^0.6 = 3.6, so a stream keeps a frame for each of its gestures (n / 4 at most)
    cfg["speed"].update(factor=rng_(0.5, 2.0), wobble=rng_(0.0, 0.2), wobble_hz=rng_(0.0, 3.0), components=draw(st.integers(0, 3)))
    cfg["scale"].update(factor=rng_(0.6, 1.4))
    cfg["trajectory"].update(amplitude_m=rng_(0.0, 0.2), frequency_hz=rng_(0.0, 3.0), components=draw(st.integers(0, 4)))
    cfg["height"].update(offset_m=rng_(-0.5, 0.5))
    cfg["orientation"].update(yaw_deg=rng_(-180, 180), hand_tilt_deg=rng_(-45, 45))
    for key in cfg:
        cfg[key]["enabled"] = draw(st.booleans())
    return cfg


@settings(max_examples=30, deadline=None)
@given(streams(), configs(), st.integers(0, 2**31))
def test_any_config_keeps_streams_valid_and_labels_true(s, cfg, seed):
    out, params = perturb(s, np.random.default_rng(seed), cfg)
    assert out.problems() == []
    assert set(params) == {k for k, v in cfg.items() if v["enabled"]}
    assert list(out.segments["label"]) == list(s.segments["label"])
    for key in ("head", "left", "right"):
        assert np.allclose(np.linalg.norm(getattr(out, key)[:, 3:].astype(np.float64), axis=1), 1.0, atol=1e-5)
    assert all(np.array_equal(getattr(apply_params(s, params), k), getattr(out, k)) for k in ARRAYS)
