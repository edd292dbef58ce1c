"""``python -m tests.fuzz``: the long fuzz run of ``make fuzz``, with counts per reader.

    python -m tests.fuzz --cases 10000 --rss-mb 2048 [--jobs 2] [--readers bvh c3d] [--keep DIR]

Readers run in ``--jobs`` processes at once (each with its own capped worker). Prints, per reader: cases, clean errors, successes, failures by kind, and the slowest case's
time and peak memory (the case's worker and isolated HDF5 reader together). Failing cases are
copied to ``--keep`` (default ``out/fuzz``). Exit status 1 when any reader had a failure.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

from tests.fuzz.cases import READERS, fuzz
from tests.fuzz.harness import ROOT, Harness, Stats


def run_reader(reader: str, cases: int, rss_mb: int, keep: Path) -> dict:
    """All cases of one reader in a harness of its own: its counts and wall seconds."""
    harness = Harness(rss_mb=rss_mb, keep=keep)
    t0 = time.perf_counter()
    try:
        fuzz(harness, reader, cases, lambda reply: None, fixed=False)
    finally:
        harness.close()
    return {"reader": reader, "wall": time.perf_counter() - t0, "stats": dataclasses.asdict(harness.stats[reader])}


def _in_child(reader: str, args) -> tuple[str, Stats, float]:
    """``run_reader`` in a process of its own (``--one``), its result as JSON on stdout."""
    cmd = [sys.executable, "-m", "tests.fuzz", "--one", reader, "--cases", str(args.cases), "--rss-mb", str(args.rss_mb),
           "--keep", str(args.keep)]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"fuzzing {reader} stopped (exit {done.returncode}): {done.stderr.strip()[-2000:]}")
    result = json.loads(done.stdout.strip().splitlines()[-1])
    return reader, Stats(**result["stats"]), result["wall"]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tests.fuzz", description=__doc__.splitlines()[0])
    p.add_argument("--cases", type=int, default=10_000, help="cases per reader (default 10000)")
    p.add_argument("--rss-mb", type=int, default=2048, help="memory cap of a case in MB (default 2048)")
    p.add_argument("--readers", nargs="*", default=list(READERS), choices=READERS)
    p.add_argument("--keep", type=Path, default=Path("out/fuzz"), help="folder for failing cases")
    p.add_argument("--jobs", type=int, default=2, help="readers fuzzed at once (default 2)")
    p.add_argument("--one", choices=READERS, help=argparse.SUPPRESS)  # internal: one reader, JSON out
    args = p.parse_args(argv)
    if args.one:
        print(json.dumps(run_reader(args.one, args.cases, args.rss_mb, args.keep)))
        return 0
    t0 = time.perf_counter()
    rows = []
    with ThreadPoolExecutor(max(1, args.jobs)) as pool:
        futures = [pool.submit(_in_child, r, args) for r in args.readers]
        for future in as_completed(futures):
            rows.append(future.result())
            print(_row(*rows[-1]), flush=True)
    rows.sort(key=lambda r: args.readers.index(r[0]))
    print("\n" + _table(rows) + f"\n\n{sum(r[1].cases for r in rows):,} cases in {time.perf_counter() - t0:.0f} s")
    for reader, stats, _ in rows:
        for kind, n in sorted(stats.kinds.items(), key=lambda kv: -kv[1])[:12]:
            print(f"  {reader}: {n} x {kind}")
        for line in stats.first_failures[:3]:
            print(f"  {reader}: e.g. {line}")
    return 1 if any(s.failed for _, s, _ in rows) else 0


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
