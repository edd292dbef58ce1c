"""The embedded sample: >= 11 minutes from varied virtual players, reproducible from its recipe."""

from __future__ import annotations

import json

import numpy as np
import pytest

from collector.sample import RECIPE_PATH, RecipeError, generate_stream, load_recipe, write_sample
from studio.cli import main as cli
from tests.collector.helpers import follows_schema, segment_directions
from touche.data import Dataset, SegmentFlag


@pytest.fixture(scope="module")
def sample(tmp_path_factory):
    out = tmp_path_factory.mktemp("sample")
    assert cli(["sample", "--out", str(out)]) == 0
    return out / "gestures.h5"


def test_sample_is_long_varied_and_valid(sample):
    with Dataset.open(sample) as ds:
        ds.check()
        streams = list(ds.streams())
        splits = ds.splits()
    total = sum(s.duration for s in streams)
    assert total >= 11 * 60
    assert {s.handedness for s in streams} == {"left", "right"}
    heights = [s.height_m for s in streams]
    assert max(heights) - min(heights) >= 0.3
    assert len({s.subject for s in streams}) == len(streams) >= 6
    assert set(splits) == {"train", "val", "test"}
    for s in streams:
        follows_schema(s)
        # a fumbled tap, or a press held on through the recovery, is no measure of the strike
        off = (s.segments["flags"] & (SegmentFlag.TOO_SHORT | SegmentFlag.TOO_LONG)) != 0
        assert np.all(segment_directions(s)[~off] > 0.8)
        assert s.class_counts()[1:].min() >= 5


def test_recipe_in_the_repository_is_what_the_sample_used(sample):
    recipe = load_recipe()
    with Dataset.open(sample) as ds:
        assert ds.attrs["recipe"] == recipe
        assert ds.names() == [p["name"] for p in recipe["players"]]


def test_generation_is_deterministic():
    kw = dict(subject="x", height_m=1.7, handedness="left", reps=1, seed=9)
    a, b = generate_stream("a", **kw), generate_stream("a", **kw)
    for key in ("t", "head", "left", "right", "button", "label", "progress"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
    np.testing.assert_array_equal(a.segments, b.segments)
    c = generate_stream("a", **dict(kw, seed=10))
    assert c.n_frames != a.n_frames or not np.array_equal(c.right, a.right)


def test_small_recipe_and_bad_recipes(tmp_path):
    recipe = {"reps": 1, "players": [{"name": "p", "height_m": 1.8, "handedness": "right", "seed": 1}]}
    path = write_sample(tmp_path / "one", recipe)
    with Dataset.open(path) as ds:
        assert ds.names() == ["p"]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"players": [{"name": "p", "height_m": 1.8, "handedness": "both", "seed": 1}]}))
    with pytest.raises(RecipeError, match=r"bad\.json: player 0: handedness"):
        write_sample(tmp_path / "x", bad)
    bad.write_text("{nope")
    with pytest.raises(RecipeError, match="not valid JSON"):
        load_recipe(bad)
    assert RECIPE_PATH.exists()


def test_a_recipe_sets_the_players_moves(tmp_path):
    """``moves`` in a recipe (or one player's) sets the moves between strikes; bad ones are refused."""
    player = {"name": "p", "height_m": 1.8, "handedness": "right", "seed": 1}
    calm = write_sample(tmp_path / "calm", {"reps": 1, "moves": {"rate": [0, 0], "recover_tempo": [1, 1]}, "players": [player]})
    restless = write_sample(tmp_path / "busy", {"reps": 1, "players": [dict(player, moves={"rate": [3, 3]})]})
    with Dataset.open(calm) as a, Dataset.open(restless) as b:
        sa, sb = a.read_stream("p"), b.read_stream("p")
    assert sb.duration > sa.duration  # the moves after the strikes take time
    np.testing.assert_array_equal(sa.segments["label"], sb.segments["label"])  # the same strikes
    bad = tmp_path / "bad.json"
    for moves, problem in (({"rate": [2, 1]}, "moves: move rate"), ({"speeed": [1, 2]}, "moves: unknown setting 'speeed'"),
                           ([1, 2], "moves: must be a JSON object")):
        bad.write_text(json.dumps({"players": [player], "moves": moves}))
        with pytest.raises(RecipeError, match=rf"bad\.json: {problem}"):
            load_recipe(bad)
    bad.write_text(json.dumps({"players": [dict(player, moves={"rate": [-1, 1]})]}))
    with pytest.raises(RecipeError, match=r"bad\.json: player 0 moves: move rate"):
        load_recipe(bad)
