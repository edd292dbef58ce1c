"""With the default ranges a strike stays a strike of its class (on the collector's virtual player).

The class is the direction in which the blade tip travels, as the player sees it. For every
good take, the angle between the tip's travel (in the head's heading frame) and its class
direction must stay inside the class's ±22.5° sector after augmentation. (The player's
strikes bend as real ones do, and its press comes as the blade turns out of the wind-up, so a
take's net travel is up to ~16° off its class before augmentation.)
"""

import numpy as np
import pytest

from augment import augment_stream
from touche.data.schema import CLASS_DIRECTIONS
from touche.geometry import blade_from_controller, yaw_of, yaw_rotation

sample = pytest.importorskip("collector.sample")


def direction_errors(s, labels=None) -> np.ndarray:
    """Degrees between each segment's tip travel and its class direction (player's view)."""
    upper = s.right if s.handedness == "right" else s.left
    tip = blade_from_controller(upper.astype(np.float64), float(s.attrs.get("blade_m", 1.0)))[:, 0]
    labels = s.segments["label"] if labels is None else labels
    out = []
    for g, label in zip(s.segments, labels):
        a, z = int(g["start"]), int(g["stop"]) - 1
        heading = yaw_rotation(np.mean(yaw_of(s.head[a : z + 1].astype(np.float64))))
        d = heading.inv().apply(tip[z] - tip[a])[0]
        v = d[:2] / np.linalg.norm(d[:2])  # (right, up)
        out.append(np.degrees(np.arccos(np.clip(v @ np.array(CLASS_DIRECTIONS[int(label)]), -1, 1))))
    return np.array(out)


@pytest.fixture(scope="module", params=["right", "left"])
def player(request):
    return sample.generate_stream("vp", subject="vp", height_m=1.7, handedness=request.param, reps=1, seed=7)


def test_the_check_tells_classes_apart(player):
    good = player.segments["flags"] == 0
    assert good.sum() >= 6
    assert direction_errors(player)[good].max() < 18.0
    wrong = (player.segments["label"] - 1 + 2) % 8 + 1  # a quarter turn off
    assert direction_errors(player, wrong)[good].min() > 60.0


def test_default_augmentation_keeps_every_strike_in_its_class(player):
    good = player.segments["flags"] == 0
    before = direction_errors(player)
    for i in range(1, 9):
        copy = augment_stream(player, i, seed=0)
        after = direction_errors(copy)
        assert after[good].max() < 21.0, (i, copy.augment)
        assert np.abs(after - before)[good].max() < 10.0
