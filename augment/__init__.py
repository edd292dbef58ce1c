"""Augment: pure perturbations of gesture streams and the N-times pipeline with provenance.

One function per perturbation (``speed``, ``scale``, ``trajectory``, ``height``,
``orientation``), each ``f(stream, rng, cfg) -> (new_stream, params)``, with its
``apply_*`` twin that applies given values. ``augment_file`` writes originals plus N copies.
"""

from augment.config import ORDER, AugmentConfigError, default_config, load_config
from augment.describe import describe
from augment.pipeline import apply_params, augment_file, augment_stream, copy_name, copy_rng, perturb
from augment.spatial import (
    apply_height,
    apply_orientation,
    apply_orientation_deg,
    apply_scale,
    apply_trajectory,
    height,
    orientation,
    scale,
    trajectory,
)
from augment.speed import apply_speed, speed

__all__ = [
    "ORDER",
    "AugmentConfigError",
    "apply_height",
    "apply_orientation",
    "apply_orientation_deg",
    "apply_params",
    "apply_scale",
    "apply_speed",
    "apply_trajectory",
    "augment_file",
    "augment_stream",
    "copy_name",
    "copy_rng",
    "default_config",
    "describe",
    "height",
    "load_config",
    "orientation",
    "perturb",
    "scale",
    "speed",
    "trajectory",
]
