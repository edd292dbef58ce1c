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
from collector.player_moves import moves_from_dict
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
    for where, spec in [("moves", recipe.get("moves"))] + [(f"player {i} moves", p.get("moves")) for i, p in enumerate(recipe["players"])]:
        if spec is not None:
            try:
                moves_from_dict(spec, where)
            except ValueError as e:
                return str(e)
    return None


def player_stream(recipe: dict, player: dict, **kw: Any) -> GestureStream:
    """The session of one player of a checked ``recipe``: its reps and moves (the player's own,
    else the recipe's); ``kw`` overrides (``reps``) or adds (``ranges``) generate_stream's."""
    moves = player.get("moves", recipe.get("moves"))
    kw.setdefault("reps", int(player.get("reps", recipe.get("reps", 5))))
    return generate_stream(
        player["name"], subject=player["name"], height_m=float(player["height_m"]), handedness=player["handedness"],
        seed=int(player["seed"]), moves=moves_from_dict(moves) if moves is not None else None, **kw,
    )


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
    with Dataset.create(out, "gestures", writer=default_writer("touche sample"), overwrite=overwrite,
                        attrs={"recipe": json.dumps(recipe, sort_keys=True)}) as ds:
        for p in recipe["players"]:
            ds.write_stream(player_stream(recipe, p))
        if recipe.get("splits"):
            ds.make_splits(dict(recipe["splits"]), seed=int(recipe.get("split_seed", 0)))
    return out
