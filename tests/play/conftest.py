"""Trained models for the fight tests, made through the command line once per session.

``smoke_runs``: a gesture recogniser and a defence model trained for a few steps (seconds) on
a short recorded session and a 2-minute synthetic mocap studio: enough to run every part of a
fight. ``quick_runs`` (for ``slow`` tests): the quick presets (400 and 1,500 steps) on the
embedded sample and a 6-minute studio, well enough trained for the fight's quality to mean
something (about 2 minutes on two free cores). ``smoke_run_folder``: ``smoke_runs`` as the
run folder a ``touche train all`` writes (what the Train page hands to the Play page).

The trainers are reached only through ``touche`` (a subprocess), as a user would.
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from studio.cli import main as cli_main

ROOT = Path(__file__).resolve().parents[2]


def touche(*args: str | Path, timeout: float = 900) -> subprocess.CompletedProcess:
    """Run ``touche ARGS`` (``python -m studio.cli``) from the project root; fails the test on error."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    r = subprocess.run([sys.executable, "-m", "studio.cli", *map(str, args)], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, f"touche {' '.join(map(str, args))} failed ({r.returncode}):\n{r.stdout}\n{r.stderr}"
    return r


def touche_error(*args: str | Path) -> str:
    """Run ``touche ARGS`` in this process expecting a user error: exit 2 and one line on stderr;
    returns the line (``touche play`` never imports the trainers)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = cli_main([str(a) for a in args])
    lines = err.getvalue().strip().splitlines()
    assert rc == 2, f"exit {rc}: {err.getvalue()}"
    assert len(lines) == 1 and "Traceback" not in err.getvalue(), err.getvalue()
    return lines[0]


@pytest.fixture(scope="session")
def smoke_runs(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("fight_smoke")
    strikes = d / "strikes.h5"
    touche("record", "--source", "simulated", "--reps", "2", "--speed", "max", "--seed", "1", "--countdown", "1",
           "--out", strikes, "--quiet")
    touche("synth-mocap", "--out", d / "studio", "--minutes", "2", "--seed", "0", "--no-bvh")
    touche("train", "gesture", strikes, "--out", d / "gesture", "--preset", "smoke", "--no-progress")
    touche("train", "defence", d / "studio" / "mocap.h5", "--out", d / "defence", "--preset", "smoke", "--no-progress")
    return {"gesture": d / "gesture", "defence": d / "defence", "mocap": d / "studio" / "mocap.h5", "strikes": strikes}


@pytest.fixture(scope="session")
def quick_runs(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("fight_quick")
    touche("sample", "--out", d / "sample")
    touche("synth-mocap", "--out", d / "studio", "--minutes", "6", "--seed", "0", "--no-bvh")
    # the quick presets with fewer steps: as good in a fight here (D blocks ~91 % of recorded strikes either way)
    touche("train", "gesture", d / "sample" / "gestures.h5", "--out", d / "gesture", "--preset", "quick", "--steps", "400",
           "--no-progress")
    touche("train", "defence", d / "studio" / "mocap.h5", "--out", d / "defence", "--preset", "quick", "--steps", "1500",
           "--no-progress")
    return {"gesture": d / "gesture", "defence": d / "defence", "mocap": d / "studio" / "mocap.h5",
            "sample": d / "sample" / "gestures.h5"}


@pytest.fixture(scope="session")
def smoke_run_folder(smoke_runs, tmp_path_factory) -> dict[str, Path]:
    """``smoke_runs`` laid out as the ``touche train all`` run folder the Train page hands to the
    Play page: RUN/gesture, RUN/defence and RUN/run.json naming the mocap file it trained on,
    written by the train-all run's own code (no training of its own: seconds)."""
    from trainers.all.folder import RunFolder, digest
    from trainers.all.settings import Settings

    run = RunFolder(tmp_path_factory.mktemp("fight_all") / "run")
    settings = Settings(gestures=str(smoke_runs["strikes"]), mocap=str(smoke_runs["mocap"]), preset="smoke", augment=0)
    run.save_state(run.begin(settings, {"gestures": digest(smoke_runs["strikes"]), "mocap": digest(smoke_runs["mocap"])}))
    for name in ("gesture", "defence"):
        shutil.copytree(smoke_runs[name], run.model_dir(name))
    return {"run": run.path, "mocap": smoke_runs["mocap"], "strikes": smoke_runs["strikes"]}
