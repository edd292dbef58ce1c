"""One hypothesis strategy per reader, and the driver both the tests and ``make fuzz`` use."""

from __future__ import annotations

from collections.abc import Callable

from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from tests.fuzz import mutations as M
from tests.fuzz.harness import Harness

# reader -> the mutation kinds applied to its seeds (see tests/fuzz/mutations.py)
KINDS = {
    "gestures_h5": {"bytes": M.byte_mutations, "h5": M.h5_mutations},
    "mocap_h5": {"bytes": M.byte_mutations, "h5": M.h5_mutations},
    "bvh": {"bytes": M.byte_mutations, "bvh_text": M.text_mutations},
    "nexus_csv": {"bytes": M.byte_mutations, "csv_text": M.text_mutations},
    "c3d": {"bytes": M.byte_mutations},
    "bundle": {"bundle": M.bundle_mutations, "bytes": M.byte_mutations},
}
READERS = tuple(KINDS)


def case_strategy(reader: str) -> st.SearchStrategy:
    kinds = KINDS[reader]
    return st.tuples(
        st.integers(0, 7),
        st.sampled_from(sorted(kinds)).flatmap(lambda k: st.tuples(st.just(k), kinds[k])),
    )


def fuzz(harness: Harness, reader: str, cases: int, on_reply: Callable[[dict], None], *, fixed: bool) -> None:
    """Run ``cases`` hypothesis cases of ``reader``; ``on_reply`` sees every worker reply
    (raise in it to fail and shrink). ``fixed``: the same cases every run (the short suite)."""

    @settings(max_examples=cases, deadline=None, database=None, derandomize=fixed, print_blob=False,
              suppress_health_check=list(HealthCheck), phases=(Phase.explicit, Phase.generate, Phase.shrink))
    @given(case=case_strategy(reader))
    def one(case) -> None:
        seed_index, (kind, ops) = case
        on_reply(harness.run(reader, seed_index, kind, ops))

    one()
