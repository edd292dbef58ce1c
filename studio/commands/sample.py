"""``touche sample``: generate the embedded gestures sample from virtual players.

Writes OUT/gestures.h5 for the recipe (default ``datasets/sample_recipe.json``): several
virtual players of different heights and both handednesses, each answering a full prompted
session; the same recipe gives the same frames.
"""

from __future__ import annotations

import time


def register(sub) -> None:
    p = sub.add_parser("sample", help="generate the embedded gestures sample (virtual players)", description=__doc__)
    p.add_argument("--out", default="datasets/sample", help="output folder (default datasets/sample)")
    p.add_argument("--recipe", default=None, help="recipe JSON (default datasets/sample_recipe.json)")
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from collector.sample import RECIPE_PATH, load_recipe, write_sample
    from touche.data import Dataset
    from touche.data.names import check_name
    from touche.data.paths import refuse_overwriting_inputs

    recipe = load_recipe(args.recipe)
    where = args.recipe or RECIPE_PATH
    check_name(recipe.get("file", "gestures.h5"), f"{where}: file")  # stays inside --out
    for p in recipe["players"]:
        check_name(p["name"], f"{where}: player name")
    out = Path(args.out) / recipe.get("file", "gestures.h5")
    refuse_overwriting_inputs([("--out", out)], [("--recipe", where)])
    t0 = time.perf_counter()
    path = write_sample(args.out, recipe)
    with Dataset.open(path) as ds:
        s = ds.summary()
    n_seg = sum(s["class_counts"].values())
    print(f"{path}: {len(s['streams'])} streams, {s['frames']:,} frames ({s['seconds'] / 60:.1f} min), "
          f"{n_seg} gestures, in {time.perf_counter() - t0:.1f} s")
    return 0
