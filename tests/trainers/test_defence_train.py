"""Trainer smoke test, evaluation report and a 60 s rollout of a model trained on a tiny fixture."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from small_data import make_mocap

from touche.data import Dataset

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def fixture_mocap(tmp_path_factory):
    return make_mocap(tmp_path_factory.mktemp("defence") / "mocap.h5")


@pytest.fixture(scope="module")
def smoke_run(fixture_mocap, tmp_path_factory):
    from trainers.defence.config import preset_config
    from trainers.defence.export import export_run
    from trainers.defence.train import train

    out = tmp_path_factory.mktemp("run")
    result = train(preset_config("smoke"), fixture_mocap, out)
    export_run(out)  # what `touche train defence` does after training
    return out, result


def test_smoke_training_writes_a_bundle_log_and_checkpoint(smoke_run):
    from touche.runtime.synthesis import DefenceNetwork

    out, result = smoke_run
    assert result["steps"] == 20
    for name in ("defence.safetensors", "defence.json", "defence.onnx", "checkpoint.json", "log.jsonl", "config.json"):
        assert (out / name).is_file(), name
    records = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    assert any("val" in r and "rollout_pose_difference" in r["val"] for r in records)
    assert all(np.isfinite(r["loss"]) for r in records if "loss" in r)
    cfg = json.loads((out / "config.json").read_text())
    assert len(cfg["split"]["train"]) == 10 and len(cfg["split"]["test"]) == 2  # 80/20 by clip
    assert not set(cfg["split"]["train"]) & set(cfg["split"]["test"])
    net = DefenceNetwork.load(out)
    assert net.grid_shape == (2, 2, 2) and net.n_joints == 24


def test_resume_continues_from_the_checkpoint(fixture_mocap, smoke_run, tmp_path):
    import shutil

    from touche import ToucheError
    from trainers.defence.config import preset_config
    from trainers.defence.train import train

    out = tmp_path / "run"
    shutil.copytree(smoke_run[0], out)
    result = train(preset_config("smoke", steps=25), fixture_mocap, out)
    assert result["steps"] == 25
    steps = [json.loads(line)["step"] for line in (out / "log.jsonl").read_text().splitlines()]
    assert steps == sorted(steps) and steps[-1] == 25 and steps.count(20) == 2  # train + val record once
    with pytest.raises(ToucheError, match=r"other settings \(lr\)"):
        train(preset_config("smoke", lr=0.5), fixture_mocap, out)


def test_learns_and_stays_stable_for_60_seconds(fixture_mocap, tmp_path):
    from trainers.defence.config import preset_config
    from trainers.defence.evaluate import evaluate_run
    from trainers.defence.train import train

    cfg = preset_config("smoke", steps=300, eval_every=300, checkpoint_every=300, rollout_every=50)
    train(cfg, fixture_mocap, tmp_path / "run")
    log = [json.loads(line) for line in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    sse = [r["sse"] for r in log if "sse" in r]
    assert np.mean(sse[-5:]) < 0.5 * np.mean(sse[:3])  # it learns
    report = evaluate_run(tmp_path / "run", fixture_mocap, tmp_path / "report.json", tmp_path / "plots")
    st = report["stability"]
    assert st["frames"] == 1800 and st["finite"]
    assert st["stable"], st
    assert abs(st["lowest_joint_m"]["min"]) < 0.1 and st["root_drift_m"] < 0.5
    assert report["pose_difference"]["mean"] < 1.0
    assert (tmp_path / "plots" / "pose_difference.png").stat().st_size > 1000
    assert (tmp_path / "plots" / "training_curves.png").stat().st_size > 1000


def test_report_has_the_issue_keys(smoke_run, fixture_mocap, tmp_path):
    from trainers.defence.evaluate import evaluate_run

    report = evaluate_run(smoke_run[0], fixture_mocap, tmp_path / "r.json")
    saved = json.loads((tmp_path / "r.json").read_text())
    assert set(saved["pose_difference"]) >= {"mean", "median", "std"}
    assert saved["paper"]["mean"] == 0.427
    assert set(saved["per_bone_share"]) >= {"sword", "right_hand", "left_hand"}
    assert sum(saved["per_bone_share"].values()) == pytest.approx(1.0)
    assert 0.0 <= saved["blade_contact_rate"] <= 1.0 and saved["n_attacks"] == 2  # no strikes: one per clip
    assert saved["blade_contact_rate_ground_truth"] == 1.0  # the fixture's blade meets the tip
    assert saved["mpjpe_m"] > 0 and report["n_clips"] == 2


def test_clips_marked_bad_by_a_curator_are_left_out(tmp_path):
    from trainers.defence.data import defence_split

    path = make_mocap(tmp_path / "m.h5", n_clips=6)
    with Dataset.edit(path) as ds:
        clip = ds.read_clip("defence_03")
        ds.write_clip(clip.replace(attrs={**clip.attrs, "flags": ["bad"]}), overwrite=True)
    with Dataset.open(path) as ds:
        split = defence_split(ds)
    assert "defence_03" not in split["train"] + split["test"]
    assert len(split["train"]) + len(split["test"]) == 5
