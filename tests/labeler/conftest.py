"""Fixtures of the labeler tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.labeler.synth import gesture_stream, planted_stream, write_gestures


@pytest.fixture
def gfile(tmp_path: Path) -> Path:
    """A gestures file of two streams: a clean one ("a") and one with planted problems."""
    path = tmp_path / "g.h5"
    planted, _ = planted_stream()
    write_gestures(path, [gesture_stream("a"), planted])
    return path
