"""The fuzz suite, short: a few dozen mutated files per reader, each in the capped worker.

``make fuzz`` runs the same cases at length (``python -m tests.fuzz``). Every case must end
in success with valid data or the reader's documented one-line error, within the time limit
and under the memory cap: never a traceback, a native crash, a hang, or a silent acceptance.
"""

from __future__ import annotations

import os

import pytest

from tests.fuzz.cases import READERS, fuzz
from tests.fuzz.harness import GOOD, Harness, describe

CASES = int(os.environ.get("TOUCHE_FUZZ_CASES", "30"))


@pytest.fixture(scope="module")
def harness():
    h = Harness(rss_mb=2048)
    yield h
    h.close()


def _must_be_clean(reply: dict) -> None:
    assert reply["outcome"] in GOOD, describe(reply)


@pytest.mark.parametrize("reader", READERS)
def test_mutated_files_end_cleanly(harness, reader):
    fuzz(harness, reader, CASES, _must_be_clean, fixed="TOUCHE_FUZZ_CASES" not in os.environ)
    stats = harness.stats[reader]
    assert stats.cases >= CASES and stats.failed == 0
