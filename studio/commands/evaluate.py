"""``touche evaluate MODEL ...``: evaluate the gesture recogniser or the defence model.

The per-model options live beside each model's CLI (``studio/commands/_gesture.py``,
``_defence.py``), which define ``register_evaluate(subparsers)``.
"""

from __future__ import annotations

from studio.commands._models import register_model_commands


def register(sub) -> None:
    register_model_commands(sub, "evaluate", __doc__)
