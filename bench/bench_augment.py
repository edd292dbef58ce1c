"""Benchmark of ``touche augment``: frames per second for factor 6 on the embedded sample.

    .venv/bin/python bench/bench_augment.py [--input FILE] [--factor 6] [--repeat 3]

Uses ``datasets/sample/gestures.h5`` (made with ``touche sample --out datasets/sample`` when
absent); if the sample command does not exist yet, a synthetic stream of 62,700 frames (the
paper's 11 minutes at 90 fps) stands in, and the output says so. Target: 6× of 62,700 frames in
≤ 3 s. The baseline, run in the same process, is factor 0: reading, checking and writing the
originals alone, which is what any tool that rewrites the file pays. Prints measurements and
ratios; asserts nothing.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from augment import augment_file, augment_stream, load_config  # noqa: E402
from augment.testing import random_stream  # noqa: E402
from touche.data import Dataset  # noqa: E402

SAMPLE = ROOT / "datasets" / "sample" / "gestures.h5"
PAPER_FRAMES = 62_700


def find_input(tmp: Path) -> tuple[Path, str]:
    if SAMPLE.exists():
        return SAMPLE, f"embedded sample {SAMPLE.relative_to(ROOT)}"
    r = subprocess.run(
        [sys.executable, "-m", "studio.cli", "sample", "--out", str(SAMPLE.parent)],
        cwd=ROOT, capture_output=True, text=True, check=False,
    )
    if r.returncode == 0 and SAMPLE.exists():
        return SAMPLE, f"embedded sample {SAMPLE.relative_to(ROOT)} (just made with `touche sample`)"
    why = (r.stderr.strip().splitlines() or ["no output"])[-1]
    path = tmp / "synthetic.h5"
    s = random_stream(np.random.default_rng(0), PAPER_FRAMES, 520, name="synthetic_s01")
    with Dataset.create(path, "gestures") as ds:
        ds.write_stream(s)
    return path, f"SYNTHETIC stream of {PAPER_FRAMES:,} frames (`touche sample` failed: {why})"


CPU: dict[int, float] = {}  # id(fn) -> best CPU seconds of the same runs


def timed(fn, repeat: int) -> float:
    """Best wall time of ``repeat`` runs (its CPU time is kept in ``CPU``: the machine is shared)."""
    best, best_cpu = float("inf"), float("inf")
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    CPU[id(fn)] = best_cpu
    return best


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--input", type=Path)
    ap.add_argument("--factor", type=int, default=6)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp_:
        tmp = Path(tmp_)
        src, what = (args.input, str(args.input)) if args.input else find_input(tmp)
        with Dataset.open(src) as ds:
            streams = list(ds.streams())
        n_in = sum(s.n_frames for s in streams)
        print(f"input: {what}: {len(streams)} streams, {n_in:,} frames")
        cfg = load_config()
        k = args.factor
        out = tmp / "out.h5"

        def run_base():
            augment_file(src, out, factor=0, overwrite=True)

        def run_full():
            augment_file(src, out, factor=k, seed=0, config=cfg, overwrite=True)

        base, full = timed(run_base, args.repeat), timed(run_full, args.repeat)
        base_cpu, full_cpu = CPU[id(run_base)], CPU[id(run_full)]
        with Dataset.open(out) as ds:
            n_out = sum(ds.n_frames(n) for n in ds.names())
        n_copies = n_out - n_in

        copies = []

        def compute():
            copies.clear()
            copies.extend(augment_stream(s, i, seed=0, cfg=cfg) for s in streams for i in range(1, k + 1))

        comp = timed(compute, args.repeat)

        def h5_write(compress: bool):
            with h5py.File(tmp / "raw.h5", "w") as f:
                for c in copies:
                    g = f.create_group(c.name)
                    for key in ("t", "head", "left", "right", "tracked", "button", "label", "progress"):
                        kw = {"compression": "gzip", "compression_opts": 1, "shuffle": True} if compress else {}
                        g.create_dataset(key, data=getattr(c, key), chunks=(min(4096, c.n_frames),) + getattr(c, key).shape[1:], **kw)

        gz = timed(lambda: h5_write(True), args.repeat)
        raw = timed(lambda: h5_write(False), args.repeat)

    print(f"factor {k}: {n_copies:,} copy frames ({n_copies / n_in:.2f}x the input; the speed warp changes lengths)")
    print(f"  baseline  factor 0 (read, check, write originals)   {base:7.3f} s wall  {base_cpu:7.3f} s CPU")
    print(f"  augment   factor {k} (end to end, best of {args.repeat})          {full:7.3f} s wall  {full_cpu:7.3f} s CPU   "
          f"{k * n_in / full:,.0f} input-frames x{k}/s, {n_out / full:,.0f} written frames/s")
    print(f"    of which perturbing in memory                   {comp:7.3f} s   {k * n_in / comp:,.0f} frames/s")
    print(f"    h5py writing the copies, gzip 1 + shuffle       {gz:7.3f} s   (uncompressed {raw:.3f} s, x{gz / max(raw, 1e-9):.1f})")
    print(f"  ratio augment / baseline                          {full / base:7.2f} wall, {full_cpu / base_cpu:.2f} CPU")
    scaled, scaled_cpu = (x * PAPER_FRAMES / max(n_in, 1) for x in (full, full_cpu))
    verdict = "meets" if scaled <= 3.0 else "misses"
    print(f"  {k}x of {PAPER_FRAMES:,} frames (scaled to the paper's size): {scaled:.2f} s wall, {scaled_cpu:.2f} s CPU "
          f"-> {verdict} the 3 s target (wall)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
