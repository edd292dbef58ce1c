"""Fixtures of the collector tests."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def recognizer_run(tmp_path_factory) -> Path:
    """A gesture recogniser run (the smoke preset on one short recording), made with the CLI."""
    from studio.cli import main as cli

    d = tmp_path_factory.mktemp("recognizer")
    data = d / "g.h5"
    assert cli(["record", "--speed", "max", "--reps", "2", "--out", str(data), "--quiet"]) == 0
    assert cli(["train", "gesture", str(data), "--out", str(d / "run"), "--preset", "smoke", "--no-progress"]) == 0
    return d / "run"
