"""Training under torchrun: 2 CPU processes (gloo) give one process's loss on the same global
batch, only rank 0 writes, and a checkpoint resumes with another world size."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from small_data import make_gestures, make_mocap

pytestmark = [pytest.mark.slow, pytest.mark.skipif(shutil.which("torchrun", path=str(Path(sys.executable).parent)) is None,
                                                   reason="torchrun is not installed")]
TORCHRUN = str(Path(sys.executable).parent / "torchrun")
# no dropout, so that a step's maths does not depend on how the batch is split
DEFENCE = ["--preset", "smoke", "--set", "dropout=0", "--set", "batch=32", "--set", "rollout_every=3",
           "--set", "eval_every=100", "--set", "checkpoint_every=100", "--no-progress"]
GESTURE = ["--preset", "smoke", "--set", "dropout=0", "--set", "batch_size=8", "--set", "tune_events=false",
           "--set", "eval_every=100", "--set", "checkpoint_every=100", "--no-progress"]


def _train(model: str, data: Path, out: Path, steps: int, procs: int, *extra: str) -> None:
    cmd = [sys.executable, "-m", "studio.cli"] if procs == 1 else [
        TORCHRUN, "--standalone", f"--nproc-per-node={procs}", "-m", "studio.cli"]
    args = [*(DEFENCE if model == "defence" else GESTURE), *extra]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    r = subprocess.run([*cmd, "train", model, str(data), "--out", str(out), "--steps", str(steps), *args],
                       capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]


def _losses(run: Path) -> dict[int, float]:
    return {r["step"]: r["loss"] for r in map(json.loads, (run / "log.jsonl").read_text().splitlines()) if "loss" in r}


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("data")
    return {"gesture": make_gestures(root / "g.h5"), "defence": make_mocap(root / "m.h5", n_clips=5)}


@pytest.mark.parametrize(("model", "rtol"), [("defence", 1e-4), ("gesture", 0.05)])
def test_two_gloo_processes_give_one_process_loss_and_one_bundle(tmp_path, data, model, rtol):
    # log_every is 10: 10 steps log once (the mean of the 10 steps' losses over the whole batch)
    one, two = tmp_path / "one", tmp_path / "two"
    _train(model, data[model], one, 10, 1)
    _train(model, data[model], two, 10, 2)
    a, b = _losses(one), _losses(two)
    assert a.keys() == b.keys() == {10}
    np.testing.assert_allclose(b[10], a[10], rtol=rtol)
    bundles = sorted(p.name for p in two.iterdir() if p.name.startswith(model))
    assert bundles == [f"{model}.json", f"{model}.onnx", f"{model}.safetensors"]  # one bundle, written once
    assert json.loads((two / f"{model}.json").read_text())["training" if model == "gesture" else "config"]
    assert not list(two.glob("*.tmp*"))


def test_a_checkpoint_of_two_processes_resumes_in_one(tmp_path, data):
    # no rollouts: a session remakes them at its first step, so with them a resumed run is
    # close to an unbroken one but not the same (docs/training.md)
    unbroken, split = tmp_path / "unbroken", tmp_path / "split"
    _train("defence", data["defence"], unbroken, 20, 1, "--set", "rollout_every=0")
    _train("defence", data["defence"], split, 10, 2, "--set", "rollout_every=0")
    assert json.loads((split / "checkpoint.json").read_text())["step"] == 10
    _train("defence", data["defence"], split, 20, 1, "--set", "rollout_every=0")  # the same run, one process
    np.testing.assert_allclose(_losses(split)[20], _losses(unbroken)[20], rtol=1e-4)


def test_train_all_under_torchrun_trains_on_every_rank_and_rank_0_does_the_rest(tmp_path, data):
    out = tmp_path / "run"
    cmd = [TORCHRUN, "--standalone", "--nproc-per-node=2", "-m", "studio.cli", "train", "all", "--gestures",
           str(data["gesture"]), "--mocap", str(data["defence"]), "--out", str(out), "--preset", "smoke",
           "--augment", "1", "--no-progress"]
    r = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"}, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    state = json.loads((out / "run.json").read_text())
    assert {"augment", "gesture", "evaluate_gesture", "export_gesture", "defence", "evaluate_defence",
            "export_defence", "report"} <= set(state["stages"])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["training"]["gesture"]["distributed"]["world_size"] == 2
    assert summary["metrics"]["defence"]["pose_difference_mean"] > 0
    assert r.stdout.count("recogniser (held-out test split)") == 1  # rank 0 alone reports
