"""``touche train|evaluate|export defence``: the commands users run, and their one-line errors."""

from __future__ import annotations

import json

import h5py
import pytest
import torch

from studio.cli import main

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def mocap(tmp_path_factory):
    from test_defence_train import make_mocap

    return make_mocap(tmp_path_factory.mktemp("cli") / "mocap.h5", n_clips=6)


def test_train_evaluate_export(mocap, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", "defence", str(mocap), "--out", str(run), "--preset", "smoke", "--steps", "6", "--no-progress",
                 "--set", "eval_every=6", "--set", "rollout_every=3"]) == 0
    assert "defence model written" in capsys.readouterr().out
    assert main(["evaluate", "defence", str(run), str(mocap), "--plots", str(tmp_path / "plots")]) == 0
    out = capsys.readouterr().out
    assert "paper 0.427" in out and "blade contact" in out and "rollout" in out
    report = json.loads((run / "report.json").read_text())
    assert report["n_clips"] >= 1 and (tmp_path / "plots" / "pose_difference.png").is_file()
    (run / "defence.onnx").unlink()
    assert main(["export", "defence", str(run)]) == 0
    assert (run / "defence.onnx").is_file()


def test_bad_inputs_are_one_line_errors(mocap, tmp_path, capsys):
    assert main(["train", "defence", str(tmp_path / "nope.h5"), "--out", str(tmp_path / "r")]) == 2
    assert capsys.readouterr().err.count("\n") == 1
    bad = tmp_path / "bad.h5"
    bad.write_bytes(b"not hdf5 at all")
    assert main(["train", "defence", str(bad), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad.h5" in err
    assert main(["train", "defence", str(mocap), "--out", str(tmp_path / "r"), "--set", "gird=[2,2,2]"]) == 2
    assert "unknown defence config keys: gird" in capsys.readouterr().err
    assert main(["evaluate", "defence", str(tmp_path / "no_run"), str(mocap)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no_run" in err


def test_file_without_defence_clips(tmp_path, capsys):
    from test_defence_train import make_mocap

    path = make_mocap(tmp_path / "m.h5", n_clips=2)
    with h5py.File(path, "r+") as f:  # relabel every clip as an attack
        for g in f["clips"].values():
            g.attrs["kind"] = "attack"
    assert main(["train", "defence", str(path), "--out", str(tmp_path / "r")]) == 2
    assert "has no defence clips" in capsys.readouterr().err
