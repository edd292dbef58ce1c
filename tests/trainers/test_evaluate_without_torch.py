"""``touche evaluate gesture|defence`` on an installation without torch (no ``train`` extra).

Runs trained in the test (smoke preset) are evaluated by the command line in a subprocess in
which ``import torch`` and ``import onnx`` fail: a ``sitecustomize`` on PYTHONPATH puts a
finder first on ``sys.meta_path`` that refuses them, as if they were not installed.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from studio.cli import main
from touche.data import Dataset

ROOT = Path(__file__).resolve().parents[2]
BLOCKER = '''
import sys


class NoTorch:
    """Refuses torch and onnx (onnxruntime stays), as if they were not installed."""

    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("torch", "onnx"):
            raise ModuleNotFoundError(f"No module named {name!r} (blocked by the test)", name=name)
        return None


sys.meta_path.insert(0, NoTorch())
'''


def _run(args: list[str], blocker: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(blocker), str(ROOT)])}
    return subprocess.run([sys.executable, *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def blocker(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("no_torch")
    (path / "sitecustomize.py").write_text(BLOCKER)
    return path


def test_the_blocker_works(blocker):
    r = _run(["-c", "import onnxruntime, numpy\nimport torch"], blocker)
    assert r.returncode == 1 and "No module named 'torch' (blocked by the test)" in r.stderr


@pytest.mark.slow
def test_evaluate_runs_without_torch(blocker, tmp_path):
    from test_defence_train import make_mocap

    from trainers.gesture.toy import toy_stream

    gestures = tmp_path / "gestures.h5"
    with Dataset.create(gestures, "gestures") as ds:
        for i in range(4):
            ds.write_stream(toy_stream(f"toy{i}", seed=i, n_gestures=4))
    mocap = make_mocap(tmp_path / "mocap.h5", n_clips=5)
    for model, data in (("gesture", gestures), ("defence", mocap)):
        run = tmp_path / model
        assert main(["train", model, str(data), "--out", str(run), "--preset", "smoke", "--no-progress"]) == 0
        out, plots = tmp_path / f"{model}_report.json", tmp_path / f"{model}_plots"
        r = _run(["-m", "studio.cli", "evaluate", model, str(run), str(data), "--out", str(out), "--plots", str(plots)], blocker)
        assert r.returncode == 0, r.stderr
        assert f"report: {out}" in r.stdout if model == "gesture" else f"report written to {out}" in r.stdout
        report = json.loads(out.read_text())
        assert (report["mid_accuracy"] >= 0.0) if model == "gesture" else (report["pose_difference"]["mean"] > 0)
        assert len(list(plots.glob("*.png"))) >= 2
    # training does need torch: it says so in one line
    r = _run(["-m", "studio.cli", "train", "gesture", str(gestures), "--out", str(tmp_path / "r"), "--preset", "smoke"], blocker)
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert "touche train: error: training needs torch, which is not installed: pip install 'touche-studio[train]'" in r.stderr
