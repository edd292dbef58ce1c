"""``python -m tests.fuzz``: the long fuzz run of ``make fuzz``, with counts per reader.

    python -m tests.fuzz --cases 10000 --rss-mb 2048 [--readers bvh c3d] [--keep DIR]

Prints, per reader: cases, clean errors, successes, failures by kind, and the slowest case's
time and peak memory (the case's worker and isolated HDF5 reader together). Failing cases are
copied to ``--keep`` (default ``out/fuzz``). Exit status 1 when a reader other than C3D (whose
fixes are pending in issue 17) had a failure.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from tests.fuzz.cases import READERS, fuzz
from tests.fuzz.harness import Harness


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tests.fuzz", description=__doc__.splitlines()[0])
    p.add_argument("--cases", type=int, default=10_000, help="cases per reader (default 10000)")
    p.add_argument("--rss-mb", type=int, default=2048, help="memory cap of a case in MB (default 2048)")
    p.add_argument("--readers", nargs="*", default=list(READERS), choices=READERS)
    p.add_argument("--keep", type=Path, default=Path("out/fuzz"), help="folder for failing cases")
    args = p.parse_args(argv)
    harness = Harness(rss_mb=args.rss_mb, keep=args.keep)
    rows = []
    try:
        for reader in args.readers:
            t0 = time.perf_counter()
            fuzz(harness, reader, args.cases, lambda reply: None, fixed=False)
            rows.append((reader, harness.stats[reader], time.perf_counter() - t0))
            print(_row(*rows[-1]), flush=True)
    finally:
        harness.close()
    print("\n" + _table(rows))
    for reader, stats, _ in rows:
        for line in stats.first_failures:
            print(f"  {reader}: {line}")
    return 1 if any(s.failed for r, s, _ in rows if r != "c3d") else 0


HEADER = ("reader", "cases", "clean errors", "successes", "failures", "slowest case", "its memory", "peak memory", "wall")


def _cells(reader, s, wall) -> tuple:
    failures = ", ".join(f"{k} {v}" for k, v in sorted(s.failures.items())) or "0"
    return (reader, f"{s.cases:,}", f"{s.errors:,}", f"{s.successes:,}", failures, f"{s.slowest_s:.2f} s",
            f"{s.slowest_kb / 1024:.0f} MB", f"{s.peak_kb / 1024:.0f} MB", f"{wall:.0f} s")


def _row(reader, s, wall) -> str:
    return "  ".join(f"{h} {c}" for h, c in zip(HEADER, _cells(reader, s, wall)))


def _table(rows) -> str:
    lines = ["| " + " | ".join(HEADER) + " |", "|" + " --- |" * len(HEADER)]
    lines += ["| " + " | ".join(_cells(*r)) + " |" for r in rows]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
