"""Finding a fight's models in run folders: the gesture and defence bundles, and the mocap used.

``touche play --run RUN`` and the Play page's "Play this run" both take one folder: RUN itself
when it holds ``gesture.json`` / ``defence.json``, else its ``gesture/`` and ``defence/``
sub-folders (the layout ``touche train all`` writes). A ``train all`` run also remembers the
mocap file it trained the defence model on (``run.json``), which holds the attack, walk and idle
clips the fight needs, so a run is enough to start a fight.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from touche import ToucheError

TRAIN_ALL_FORMAT = "touche-train-all"  # trainers.all.folder.FORMAT (play never imports trainers)


def find_runs(run, gesture_run=None, defence_run=None) -> tuple[Path, Path | None]:
    """The gesture and defence run folders from ``run`` or the two separate ones."""
    if run:
        if gesture_run or defence_run:
            raise ToucheError("give --run, or --gesture-run and --defence-run, not both")
        return bundle_in(Path(run), "gesture"), bundle_in(Path(run), "defence")
    if not gesture_run:
        raise ToucheError("--gesture-run RUN (or --run RUN holding both bundles) is needed")
    return Path(gesture_run), Path(defence_run) if defence_run else None


def bundle_in(run: Path, name: str) -> Path:
    """The folder holding ``NAME.json``: ``run`` or ``run/NAME``; a one-line error when neither does."""
    for folder in (run, run / name):
        if (folder / f"{name}.json").is_file():
            return folder
    if not run.is_dir():
        raise ToucheError(f"{run}: no such run folder")
    raise ToucheError(f"{run}: holds no {name} bundle ({name}.json here or in {name}/)")


def run_mocap(run: str | os.PathLike) -> Path | None:
    """The mocap file a ``train all`` run trained on (``run.json``), when it is still there; None
    for another kind of folder or a file that has gone."""
    state = Path(run) / "run.json"
    try:
        d = json.loads(state.read_text(encoding="utf-8")) if state.is_file() and state.stat().st_size < 1 << 20 else None
    except (OSError, ValueError):
        return None
    if not isinstance(d, dict) or d.get("format") != TRAIN_ALL_FORMAT:
        return None
    inputs, settings = d.get("inputs") or {}, d.get("settings") or {}
    for value in ((inputs.get("mocap") or {}).get("path") if isinstance(inputs, dict) else None,
                  settings.get("mocap") if isinstance(settings, dict) else None):
        if isinstance(value, str) and value:
            path = Path(value)  # inputs: resolved when the run started; settings: as the user gave it
            if path.is_file():
                return path
    return None
