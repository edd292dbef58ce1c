"""The recogniser's quality bar, end to end (slow, ~4-5 min on 2 cores): sample -> augment x6 -> quick ->
mid accuracy >= 0.90 on virtual players the training never saw (other seeds and heights), and
the same players mirrored (left <-> right) recognised as the mirrored classes."""

import pytest
import torch

from studio.cli import main
from touche.data import Dataset
from touche.features.gesture import MIRRORED_CLASS, mirror_stream
from trainers.gesture.config import preset_config
from trainers.gesture.evaluate import evaluate_run
from trainers.gesture.train import train

HELDOUT = {
    "description": "held-out virtual players (test)",
    "reps": 3,
    "players": [
        {"name": "ho01", "height_m": 1.50, "handedness": "right", "seed": 901},
        {"name": "ho02", "height_m": 1.71, "handedness": "left", "seed": 902},
        {"name": "ho03", "height_m": 2.02, "handedness": "right", "seed": 906},
    ],
}


@pytest.mark.slow
def test_quick_preset_reaches_the_bar_on_unseen_players(tmp_path):
    sample = pytest.importorskip("collector.sample")
    torch.set_num_threads(1)
    data = sample.write_sample(tmp_path / "sample")
    held = sample.write_sample(tmp_path / "heldout", HELDOUT)
    aug = tmp_path / "x6.h5"
    assert main(["augment", str(data), "--out", str(aug), "--factor", "6", "--seed", "0", "--no-progress"]) == 0
    train(preset_config("quick"), aug, tmp_path / "run")
    report = evaluate_run(tmp_path / "run", held)
    assert report["data"]["split"] == "all" and report["data"]["heights_m"] == [1.5, 1.71, 2.02]
    assert report["mid_accuracy"] >= 0.90
    assert report["events"]["f1"] >= 0.8
    # a mirrored recording gives the mirrored class: the players mirrored, their classes with them
    mirrored = tmp_path / "mirrored.h5"
    with Dataset.open(held, kind="gestures") as src, Dataset.create(mirrored, "gestures") as dst:
        for name in src.names():
            dst.write_stream(mirror_stream(src.read_stream(name)))
    m = evaluate_run(tmp_path / "run", mirrored)
    assert m["mid_accuracy"] >= 0.90 and m["events"]["f1"] >= 0.8
    confusion = m["confusion"]["matrix"]
    for c in range(1, 9):  # the frames of each class (a strike of MIRRORED_CLASS[c] mirrored) are mostly taken for c
        assert max(range(9), key=lambda k: confusion[c][k]) == c, (c, MIRRORED_CLASS[c], confusion[c])
