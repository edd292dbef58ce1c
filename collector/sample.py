"""The embedded sample: gestures streams from virtual players, generated as fast as possible.

``generate_stream`` runs a whole prompted session (:class:`~collector.session.Session`) against
the simulated device (:class:`~collector.devices.simulated.SimulatedDevice`) through the same
:class:`~collector.recorder.Recorder` as a live recording, without waiting for the clock, and
returns the stream in memory. ``write_sample`` writes ``gestures.h5`` for the recipe
``datasets/sample_recipe.json`` (players of several heights and both handednesses); the same
recipe gives the same frames.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from collector.devices.simulated import SimulatedDevice
from collector.recorder import MemorySink, Recorder
from collector.session import Session, SessionConfig, Subject
from touche import ToucheError
from touche.data import Dataset, GestureStream
from touche.data.store import default_writer

RECIPE_PATH = Path(__file__).resolve().parents[1] / "datasets" / "sample_recipe.json"
SAMPLE_STARTED = "2026-01-01T00:00:00+00:00"  # fixed, so that the sample is reproducible


class RecipeError(ToucheError):
    pass


def generate_stream(
    name: str,
    *,
    subject: str,
    height_m: float,
    handedness: str,
    reps: int,
    seed: int,
    config: SessionConfig | None = None,
    **device_kw: Any,
) -> GestureStream:
    """One session of a virtual player: ``reps`` good takes of every class, in memory."""
    config = config or SessionConfig(reps=reps, seed=seed)
    subj = Subject(name=subject, height_m=height_m, handedness=handedness)
    device = SimulatedDevice(height_m=height_m, handedness=handedness, seed=seed, blade_m=config.blade_m, **device_kw)
    session = Session(config=config, subject=subj)
    sink = MemorySink()
    device.open()
    Recorder(device, session, sink, realtime=False).run()
    device.close()
    return sink.to_stream(
        name, subject=subject, source="simulated", started=SAMPLE_STARTED, height_m=height_m,
        handedness=handedness,
        attrs={"blade_m": config.blade_m, "session_seed": seed, "reps": reps, "grip_m": device.player.grip_m},
    )


def load_recipe(path: str | os.PathLike | None = None) -> dict:
    path = Path(path) if path else RECIPE_PATH
    try:
        recipe = json.loads(path.read_text())
    except FileNotFoundError:
        raise RecipeError(f"{path}: no such recipe file") from None
    except json.JSONDecodeError as e:
        raise RecipeError(f"{path}: not valid JSON ({e.msg} at line {e.lineno})") from None
    problem = _recipe_problem(recipe)
    if problem:
        raise RecipeError(f"{path}: {problem}")
    return recipe


def _recipe_problem(recipe: Any) -> str | None:
    if not isinstance(recipe, dict) or not isinstance(recipe.get("players"), list) or not recipe["players"]:
        return "needs a non-empty 'players' list"
    if not isinstance(recipe.get("reps", 5), int) or recipe.get("reps", 5) < 1:
        return "'reps' must be a positive integer"
    for i, p in enumerate(recipe["players"]):
        if not isinstance(p, dict):
            return f"player {i} is not an object"
        for key in ("name", "height_m", "handedness", "seed"):
            if key not in p:
                return f"player {i} has no {key!r}"
        if p["handedness"] not in ("right", "left"):
            return f"player {i}: handedness must be 'right' or 'left'"
    return None


def write_sample(out_dir: str | os.PathLike, recipe: dict | str | os.PathLike | None = None, *,
                 overwrite: bool = True) -> Path:
    """Generate the sample into ``out_dir/gestures.h5`` (returned) for ``recipe`` (dict or path)."""
    if not isinstance(recipe, dict):
        recipe = load_recipe(recipe)
    else:
        problem = _recipe_problem(recipe)
        if problem:
            raise RecipeError(f"sample recipe: {problem}")
    out = Path(out_dir) / recipe.get("file", "gestures.h5")
    reps = int(recipe.get("reps", 5))
    with Dataset.create(out, "gestures", writer=default_writer("touche sample"), overwrite=overwrite,
                        attrs={"recipe": json.dumps(recipe, sort_keys=True)}) as ds:
        for p in recipe["players"]:
            stream = generate_stream(
                p["name"], subject=p["name"], height_m=float(p["height_m"]), handedness=p["handedness"],
                reps=int(p.get("reps", reps)), seed=int(p["seed"]),
            )
            ds.write_stream(stream)
        if recipe.get("splits"):
            ds.make_splits(dict(recipe["splits"]), seed=int(recipe.get("split_seed", 0)))
    return out
