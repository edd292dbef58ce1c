"""Benchmark: import + cleaning of the synthetic studio against its ground truth.

    .venv/bin/python bench/bench_mocap.py                      # a fresh 3-minute studio (seed 0)
    .venv/bin/python bench/bench_mocap.py --studio DIR         # a studio from touche synth-mocap
    .venv/bin/python bench/bench_mocap.py --minutes 15 --auto-clusters

Prints, over every take:
- gap filling: RMSE of each method on the samples it filled, against plain linear
  interpolation of the same samples (the baseline), at the capture rate, before filtering;
- the share of injected spikes and label swaps the cleaning report names (and false finds);
- the time of read + clean (as ``touche import-mocap`` does it) against ezc3d's bare read of
  the same files, in this process;
- the mapped skeleton of ``import_manifest`` against ``ground_truth.h5``: joint and blade
  errors, and the blade-contact share at the defence clips' contact frames.
Measurements only; nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from collector.mocap.c3d import read_c3d
from collector.mocap.clean import clean
from collector.mocap.importer import import_manifest
from collector.synth.score import score_take, truth_in_room
from collector.synth.studio import write_studio
from touche.data import Dataset
from touche.geometry import closest_points_segments

METHODS = ("spline", "rigid", "pattern", "two_markers", "partners")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--studio", help="an existing studio folder (touche synth-mocap --out DIR)")
    ap.add_argument("--minutes", type=float, default=3.0, help="minutes of a fresh studio (default 3)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--auto-clusters", action="store_true", help="let cleaning find the clusters (default: clean.json's)"
    )
    args = ap.parse_args()

    tmp = None
    if args.studio:
        studio = Path(args.studio)
    else:
        tmp = tempfile.TemporaryDirectory(prefix="bench_mocap_")
        studio = Path(tmp.name)
        t = time.perf_counter()
        write_studio(studio, minutes=args.minutes, seed=args.seed)
        print(f"studio: {args.minutes:g} min, seed {args.seed}, written in {time.perf_counter() - t:.1f} s")
    record = json.loads((studio / "faults.json").read_text())
    info = json.loads((studio / "studio.json").read_text())
    clean_opts = {} if args.auto_clusters else json.loads((studio / "clean.json").read_text())
    print(
        f"{studio}: {info['clips']} takes, {info['seconds'] / 60:.1f} min at {info['rate_hz']:g} Hz, {info['markers']} markers"
    )
    print(f"clusters: {'found from rigid distances' if args.auto_clusters else 'from clean.json (the marker set)'}")

    import ezc3d

    with Dataset.open(studio / "ground_truth.h5") as ds:
        skeleton = ds.skeleton
        clips = list(ds.clips())
    sq = {m: [] for m in METHODS}
    sq_lin = {m: [] for m in METHODS}
    totals = dict.fromkeys(
        ("spikes_injected", "spikes_found", "spikes_false", "swaps_injected", "swaps_found", "swaps_reported"), 0
    )
    t_bare = t_import = 0.0
    marker_sq: list[float] = []
    for c in clips:
        path = studio / "takes" / f"{c.name}.c3d"
        rec = record["takes"][c.name]
        t = time.perf_counter()
        ezc3d.c3d(str(path))
        t_bare += time.perf_counter() - t
        t = time.perf_counter()
        m = read_c3d(path)
        clean(m, clean_opts)  # as the importer does: to 30 fps, filtered
        t_import += time.perf_counter() - t
        # scoring at the capture rate, before the filter
        cl, rep = clean(m, {**clean_opts, "lowpass_hz": None, "target_rate": None})
        raw, _ = clean(m, {"lowpass_hz": None, "target_rate": None, "fill": [], "spikes": False, "swaps": False})
        s = score_take(truth_in_room(c, skeleton, rec["rate"], rec["placement"]), raw, cl, rep, rec)
        for k in METHODS:
            sq[k] += s["sq"].get(k, [])
            sq_lin[k] += s["sq_linear"].get(k, [])
        for k in totals:
            totals[k] += s[k]
        marker_sq.append(s["marker_rmse_m"] ** 2)

    print(
        "\ngap filling at the capture rate (RMSE over the filled samples, against linear interpolation of the same samples)"
    )
    print(f"  {'method':<11} {'samples':>8} {'RMSE mm':>9} {'linear mm':>10} {'linear/method':>14}")
    for k in METHODS:
        if not sq[k]:
            print(f"  {k:<11} {0:>8}")
            continue
        r, rl = np.sqrt(np.mean(sq[k])) * 1e3, np.sqrt(np.mean(sq_lin[k])) * 1e3 if sq_lin[k] else float("nan")
        print(f"  {k:<11} {len(sq[k]):>8,} {r:>9.2f} {rl:>10.2f} {rl / r:>13.1f}x")
    print(
        f"  every cleaned sample against the truth: RMSE {np.sqrt(np.mean(marker_sq)) * 1e3:.2f} mm (noise {info['fault_config']['noise_m'] * 1e3:.1f} mm per axis)"
    )
    si, sf = totals["spikes_injected"], totals["spikes_found"]
    wi, wf = totals["swaps_injected"], totals["swaps_found"]
    print(f"\nspikes: {sf}/{si} injected samples found ({sf / max(si, 1):.0%}), {totals['spikes_false']} false finds")
    print(
        f"swaps:  {wf}/{wi} injected swaps found ({wf / max(wi, 1):.0%}), {totals['swaps_reported'] - wf} reported that were not injected"
    )
    print(
        f"\ntime over {len(clips)} files: ezc3d bare read {t_bare:.2f} s; read + clean {t_import:.2f} s ({t_import / t_bare:.1f}x the bare read)"
    )

    with tempfile.TemporaryDirectory(prefix="bench_mocap_import_") as d:
        t = time.perf_counter()
        results = import_manifest(studio / "manifest.json", Path(d) / "mocap.h5", clean_options=clean_opts)
        t_map = time.perf_counter() - t
        failed = [r for r in results if r.error]
        err, err_sw, contacts = [], [], []
        with Dataset.open(Path(d) / "mocap.h5") as got:
            names = set(got.names())
            for c in clips:
                if c.name not in names:
                    continue
                i = got.read_clip(c.name)
                n = min(c.n_frames, i.n_frames)
                err.append(np.linalg.norm(i.joint_pos[:n] - c.joint_pos[:n], axis=-1).ravel())
                err_sw.append(
                    np.linalg.norm(
                        np.concatenate(
                            [i.sword[:n] - c.sword[:n], i.opponent_sword[:n] - c.opponent_sword[:n]], axis=1
                        ),
                        axis=-1,
                    ).ravel()
                )
                if c.kind == "defence":
                    tc = np.array([f for f in c.attrs["contacts"] if f < n], dtype=int)
                    _, _, dist = closest_points_segments(
                        i.sword[tc, 0], i.sword[tc, 1], i.opponent_sword[tc, 0], i.opponent_sword[tc, 1]
                    )
                    contacts.append(dist)
        e, es = np.concatenate(err), np.concatenate(err_sw)
        dc = np.concatenate(contacts) if contacts else np.zeros(0)
        print(
            f"\nimport_manifest (read, clean, map, 30 fps) of {len(results)} takes in {t_map:.1f} s, {len(failed)} failed"
        )
        print(
            f"  joints vs ground truth: mean {e.mean() * 1e3:.2f} mm, p99 {np.percentile(e, 99) * 1e3:.2f} mm, max {e.max() * 1e3:.1f} mm"
        )
        print(
            f"  blade ends (tip, hilt, both blades): mean {es.mean() * 1e3:.2f} mm, p99 {np.percentile(es, 99) * 1e3:.2f} mm"
        )
        if dc.size:
            print(
                f"  blade contact (< 3 cm) at the {dc.size} contact frames: {np.mean(dc < 0.03):.1%} (ground truth: 100%)"
            )
        for r in failed:
            print(f"  failed: {r.error}")
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
