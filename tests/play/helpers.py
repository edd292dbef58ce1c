"""Small in-memory models and clips for fight tests that need no training.

The random models exercise the loop's mechanics (shapes, events, determinism, blending); what
the character does with them means nothing. Tests of the fight's quality use trained models
(``tests/play/conftest.py``).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from collector.synth.fighter import generate_clips
from touche.features import defence as F
from touche.features.gesture import N_FEATURES, FeatureNormalizer, FeatureSpec
from touche.runtime.clips import ClipLibrary
from touche.runtime.recognizer import CLASSES, ConvLayer, ConvNet, EventConfig, GestureRecognizer
from touche.runtime.synthesis import DefenceNetwork


def random_network(n_joints: int = 24, seed: int = 0, hidden: int = 20) -> DefenceNetwork:
    """A residual defence network with small random weights (the pose barely moves)."""
    rng = np.random.default_rng(seed)
    n_in, n_out, k = F.n_inputs(n_joints), F.n_outputs(n_joints), 4 * 4 * 2
    dims = [n_in, hidden, hidden, n_out]
    t = {}
    for i in range(3):
        t[f"W{i}"] = (0.1 * rng.standard_normal((k, dims[i], dims[i + 1])) / np.sqrt(dims[i])).astype(np.float32)
        t[f"b{i}"] = (0.05 * rng.standard_normal((k, dims[i + 1]))).astype(np.float32)
    t["x_mean"], t["x_std"] = np.zeros(n_in, np.float32), np.ones(n_in, np.float32)
    t["y_mean"], t["y_std"] = np.zeros(n_out, np.float32), np.full(n_out, 0.002, np.float32)
    meta = {"n_joints": n_joints, "blade_length_m": 0.9, "residual": True, "n_layers": 3,
            "grid": {"shape": [4, 4, 2], "lo": [-0.6, 0.0, 0.3], "size": [1.2, 2.0, 0.7]}}
    return DefenceNetwork(t, meta)


def random_recognizer(seed: int = 0) -> GestureRecognizer:
    rng = np.random.default_rng(seed)
    c = 16
    layers = [ConvLayer(0.3 * rng.standard_normal((c, N_FEATURES, 4)), 0.1 * rng.standard_normal(c), 4),
              ConvLayer(0.3 * rng.standard_normal((c, c, 4)), 0.1 * rng.standard_normal(c), 1)]
    norm = FeatureNormalizer(mean=np.zeros(N_FEATURES), std=np.ones(N_FEATURES))
    net = ConvNet(layers, rng.standard_normal((len(CLASSES), c)), rng.standard_normal(len(CLASSES)),
                  rng.standard_normal(c), np.zeros(1), norm)
    return GestureRecognizer(net, FeatureSpec(), EventConfig())


@lru_cache(maxsize=2)
def synthetic_clips(minutes: float = 1.5, seed: int = 0):
    """(skeleton, clips) of the synthetic fighter: every kind, attacks in every direction."""
    return generate_clips(minutes, seed)


def library(minutes: float = 1.5) -> ClipLibrary:
    skeleton, clips = synthetic_clips(minutes)
    return ClipLibrary(skeleton, clips, source="synthetic")
