"""Benchmark: mocap import and cleaning, on the synthetic studio (known truth) and on real files.

    .venv/bin/python bench/bench_mocap.py                      # a fresh 3-minute studio (seed 0)
    .venv/bin/python bench/bench_mocap.py --studio DIR         # a studio from touche synth-mocap
    .venv/bin/python bench/bench_mocap.py --minutes 15 --auto-clusters
    .venv/bin/python bench/bench_mocap.py --real               # the real trials in ../shared/data
    .venv/bin/python bench/bench_mocap.py --real DIR --rounds 64

The studio run prints, over every take:
- gap filling: RMSE of each method on the samples it filled, against plain linear
  interpolation of the same samples (the baseline), at the capture rate, before filtering;
- the share of injected spikes and label swaps the cleaning report names (and false finds);
- the time of read + clean (as ``touche import-mocap`` does it) against ezc3d's bare read of
  the same files, in this process;
- the mapped skeleton of ``import_manifest`` against ``ground_truth.h5``: joint and blade
  errors, and the blade-contact share at the defence clips' contact frames.

The real run (``--real``) prints, for every complete real trial it finds (a marker file with
three or more trajectories recorded in every frame; copies of one trial counted once):
- gap filling scored by ``collector.mocap.gap_eval``: gaps of 5-40 frames cut out of the complete
  trajectories, the share of cut frames filled and their RMSE against linear interpolation;
- for every real C3D file: read + clean (our reader, default cleaning to 30 fps) against
  ezc3d's bare read of the same file, best of ``--repeat`` runs each, interleaved, in this
  process; and what reading through ezc3d in a child process (the fallback) costs.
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

from collector.mocap.c3d import MocapReadError, read_c3d
from collector.mocap.c3d_format import C3DFormatError
from collector.mocap.c3d_isolated import read_isolated
from collector.mocap.clean import clean
from collector.mocap.gap_eval import complete_markers, evaluate, recorded
from collector.mocap.importer import import_manifest, read_source
from collector.mocap.markers import Markers
from collector.synth.score import score_take, truth_in_room
from collector.synth.studio import write_studio
from touche.data import Dataset
from touche.geometry import closest_points_segments

METHODS = ("rigid", "pattern", "spline", "two_markers", "low_rank")
SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--studio", help="an existing studio folder (touche synth-mocap --out DIR)")
    ap.add_argument("--minutes", type=float, default=3.0, help="minutes of a fresh studio (default 3)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--auto-clusters", action="store_true", help="let cleaning find the clusters (default: clean.json's)"
    )
    ap.add_argument("--real", nargs="?", const=str(SHARED), help=f"real trials in this folder (default {SHARED})")
    ap.add_argument("--rounds", type=int, default=32, help="--real: cut-and-fill rounds per trial (default 32)")
    ap.add_argument("--repeat", type=int, default=5, help="--real: timing runs per file, best kept (default 5)")
    ap.add_argument("--mutations", type=int, default=0, help="--real: also N byte-mutated copies of a real C3D, ours vs ezc3d")
    args = ap.parse_args()
    if args.real:
        run_real(Path(args.real), args.rounds, args.repeat)
        if args.mutations:
            real_mutations(Path(args.real) / "c3d-encodings" / "pc_real.c3d", args.mutations)
        return 0
    return run_studio(args)


def run_studio(args: argparse.Namespace) -> int:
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

    print_fill_table(sq, sq_lin)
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
    studio_mapping(studio, clips, clean_opts)
    if tmp is not None:
        tmp.cleanup()
    return 0


def print_fill_table(sq: dict[str, list[float]], sq_lin: dict[str, list[float]]) -> None:
    print(
        "\ngap filling at the capture rate (RMSE over the filled samples, against linear interpolation of the same samples)"
    )
    print(f"  {'method':<11} {'samples':>8} {'RMSE mm':>9} {'linear mm':>10} {'linear/method':>14}")
    for k in METHODS:
        if not sq[k]:
            print(f"  {k:<11} {0:>8}")
            continue
        r = np.sqrt(np.mean(sq[k])) * 1e3
        rl = np.sqrt(np.mean(sq_lin[k])) * 1e3 if sq_lin[k] else float("nan")
        print(f"  {k:<11} {len(sq[k]):>8,} {r:>9.2f} {rl:>10.2f} {rl / r:>13.1f}x")
    all_sq = [x for k in METHODS for x in sq[k]]
    all_lin = [x for k in METHODS for x in sq_lin[k]]
    if all_sq:
        print(
            f"  all filled samples: {len(all_sq):,}, RMSE {np.sqrt(np.mean(all_sq)) * 1e3:.2f} mm against linear "
            f"{np.sqrt(np.mean(all_lin)) * 1e3:.2f} mm"
        )


def studio_mapping(studio: Path, clips: list, clean_opts: dict) -> None:
    """The mapped skeleton of ``import_manifest`` against ``ground_truth.h5``."""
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


# --- real files ------------------------------------------------------------------------------
def real_marker_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*") if p.is_file() and p.suffix.lower() in (".c3d", ".csv"))


def real_trials(folder: Path) -> list[tuple[Path, Markers, list[Path]]]:
    """(file, markers, copies) of every complete real trial: three or more trajectories
    recorded in every frame of at least 30 frames; a trial stored twice (C3D and CSV, six
    encodings) is counted once, with its copies listed."""
    out: list[tuple[Path, Markers, list[Path]]] = []
    seen: dict[tuple, int] = {}
    for path in real_marker_files(folder):
        try:
            m = read_source(path)
        except (MocapReadError, ValueError) as e:
            print(f"  not read: {e}")
            continue
        if not isinstance(m, Markers) or m.n_frames < 30 or complete_markers(m) < 3:
            continue
        key = (m.n_frames, m.rate, m.labels)
        if key in seen:
            out[seen[key]][2].append(path)
            continue
        seen[key] = len(out)
        out.append((path, m, []))
    return out


def run_real(folder: Path, rounds: int, repeat: int) -> None:
    print(f"real trials in {folder}")
    trials = real_trials(folder)
    print(f"\ngap filling: gaps of 5-40 frames cut out of complete trajectories, {rounds} rounds per trial")
    print(f"  {'trial':<36} {'Hz':>5} {'frames':>6} {'complete':>8} {'cut':>6} {'covered':>8} {'RMSE mm':>8} {'linear mm':>9} {'ratio':>6}")
    for path, m, copies in trials:
        raw = recorded(m)
        v = np.linalg.norm(np.diff(raw.positions, axis=0), axis=-1) * m.rate
        static = np.nanpercentile(v, 95) < 0.1  # m/s: a standing calibration, not motion
        s = evaluate(m, rounds=rounds)
        note = " (static)" if static else ""
        print(
            f"  {path.name[:36]:<36} {m.rate:>5g} {m.n_frames:>6} {complete_markers(m):>8} {s.cut_frames:>6} {s.covered:>8.1%} "
            f"{s.rmse_m * 1e3:>8.2f} {s.linear_m * 1e3:>9.2f} {s.ratio:>5.3f}x{note}"
        )
        print(f"      filled by {', '.join(f'{k} {n:,}' for k, n in s.methods.items() if n)}" + (f"; same trial: {', '.join(p.name for p in copies)}" if copies else ""))
    real_speed(folder, repeat)


def _best(fn, repeat: int) -> float:
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def real_speed(folder: Path, repeat: int) -> None:
    import ezc3d

    files = [p for p in real_marker_files(folder) if p.suffix.lower() == ".c3d"]
    print(f"\nspeed: read + clean (default cleaning, to 30 fps) against ezc3d's bare read, best of {repeat}, same process")
    print("  (our reader runs in this process; ezc3d in a child process is only the fallback, timed apart)")
    print(f"  {'file':<36} {'ezc3d ms':>9} {'read ms':>8} {'clean ms':>9} {'read+clean':>10} {'ratio':>6} {'ezc3d child ms':>15}")
    tot_bare = tot_ours = 0.0
    for path in files:
        try:
            ezc3d.c3d(str(path))
            m = read_c3d(path)
        except (RuntimeError, OSError, ValueError, MocapReadError) as e:
            print(f"  {path.name[:36]:<36} skipped: {str(e).splitlines()[0][:90]}")
            continue
        bare = _best(lambda p=path: ezc3d.c3d(str(p)), repeat)
        read = _best(lambda p=path: read_c3d(p), repeat)
        cl = _best(lambda m=m: clean(m), repeat)
        try:
            child = _best(lambda p=path: read_isolated(p, "ezc3d"), 1)
        except C3DFormatError:
            child = float("nan")
        tot_bare += bare
        tot_ours += read + cl
        print(
            f"  {path.name[:36]:<36} {bare * 1e3:>9.1f} {read * 1e3:>8.1f} {cl * 1e3:>9.1f} {(read + cl) * 1e3:>10.1f} "
            f"{(read + cl) / bare:>5.2f}x {child * 1e3:>15.0f}"
        )
    if tot_bare:
        print(f"  all files: ezc3d {tot_bare * 1e3:.1f} ms, read + clean {tot_ours * 1e3:.1f} ms: {tot_ours / tot_bare:.2f}x the bare read")


def real_mutations(base: Path, n: int, seed: int = 2) -> None:
    """``n`` copies of ``base`` with one or two bytes of the header or parameter section
    overwritten (seeded): our reader in this process, ezc3d in a child (10 s each)."""
    import subprocess

    raw = base.read_bytes()
    end = (raw[0] - 1) * 512 + raw[(raw[0] - 1) * 512 + 2] * 512
    rng = np.random.default_rng(seed)
    ours = {"read": 0, "one-line error": 0, "traceback": 0}
    ez = {"read": 0, "error": 0, "crash": 0, "hang": 0}
    slowest = 0.0
    with tempfile.TemporaryDirectory(prefix="bench_mocap_mut_") as d:
        f = Path(d) / "m.c3d"
        for _ in range(n):
            b = bytearray(raw)
            for at in rng.integers(0, end, size=rng.integers(1, 3)):
                b[at] = rng.integers(0, 256)
            f.write_bytes(bytes(b))
            t = time.perf_counter()
            try:
                read_c3d(f, reader="touche")
                ours["read"] += 1
            except MocapReadError as e:
                ours["one-line error" if "\n" not in str(e) else "traceback"] += 1
            except Exception:  # anything else escaping is a bug: counted, never hidden
                ours["traceback"] += 1
            slowest = max(slowest, time.perf_counter() - t)
            try:
                r = subprocess.run([sys.executable, "-c", f"import ezc3d; ezc3d.c3d({str(f)!r})"], capture_output=True, timeout=10, check=False)
                ez["crash" if r.returncode < 0 else "read" if r.returncode == 0 else "error"] += 1
            except subprocess.TimeoutExpired:
                ez["hang"] += 1
    print(f"\n{n} byte-mutated copies of {base.name} (header and parameter section):")
    print(f"  ours:  {ours}, slowest {slowest * 1e3:.1f} ms")
    print(f"  ezc3d: {ez} (hang: more than 10 s)")


if __name__ == "__main__":
    raise SystemExit(main())
