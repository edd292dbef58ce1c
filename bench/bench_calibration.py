"""Benchmark: the virtual player against real strikes, measured the same way.

    .venv/bin/python bench/bench_calibration.py                       # print the table
    .venv/bin/python bench/bench_calibration.py --plots docs/img      # and write the PNGs

The real side: the CMU swordplay clips and the Bandai Namco slash in ``../shared/data``,
turned into 90 Hz streams by ``collector.mocap.to_stream``; the virtual side: the players of
the embedded sample's recipe (``datasets/sample_recipe.json``), or ``--recipe``. Both are cut
by the same segmenter and measured by ``collector.strike_stats`` (the virtual side keeps the
proposed strikes that fall in one of its takes). Prints, per measure, the median and the
interquartile range of each side and whether each median lies in the other's range; then
the mapping checks of the CMU clips, the segments proposed on each real clip, and how the
segmenter agrees with the virtual players' own takes. Measurements only; nothing is asserted.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from collector.calibration import REAL_CLIPS, agreement, real_streams, table_of, virtual_streams
from collector.mocap.bvh import read_bvh
from collector.mocap.mapping import load_mapping, map_bvh
from collector.strike_stats import MEASURES, MIN_JUDGED, REST_MEASURES, STREAM_MEASURES, compare, speed_profiles
from touche.data.schema import CLASSES
from touche.skeleton import JOINTS, PARENTS

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"
UNITS = {"duration_s": "s", "peak_speed": "m/s", "mean_speed": "m/s", "peak_hand_speed": "m/s", "peak_at": "",
         "path_m": "m", "curvature": "", "early_turn": "rad", "windup_s": "s", "windup_height_m": "m", "turn_slowest": "", "turn_still_s": "s", "windup_peak": "", "head_travel_m": "m", "head_peak_speed": "m/s", "hands_together": "", "fast_between": "",
         "fast_s": "s", "hand_below_m": "m", "hand_ahead_m": "m", "blade_elevation": "rad", "blade_start": "rad", "blade_mid": "rad", "blade_end": "rad", "blade_turn": "rad", "rest_below_m": "m",
         "rest_ahead_m": "m", "rest_across_m": "m", "rest_elevation": "rad", "rest_azimuth": "rad"}


def print_table(result: dict) -> None:
    print(f"{'measure':18s} {'virtual median [IQR]':>26s} {'real median [IQR]':>26s}  n v/r  overlap")
    for m, d in result.items():
        v, r = d["virtual"], d["real"]
        print(f"{m:18s} {v['median']:8.3f} [{v['q1']:6.3f} {v['q3']:6.3f}] {r['median']:8.3f} [{r['q1']:6.3f} {r['q3']:6.3f}]"
              f"  {v['n']}/{r['n']}  {'yes' if d['overlap'] else 'NO'}{'' if d['judged'] else ' (too few to judge)'}")
    judged = [d for d in result.values() if d["judged"]]
    print(f"every median within the other's IQR: {all(d['overlap'] for d in result.values())}; "
          f"of the {len(judged)} measures with {MIN_JUDGED}+ values on each side: {all(d['overlap'] for d in judged)}")


def print_mapping_checks(shared: Path) -> None:
    """On the CMU clips: bone-length spread, the left hand on the blade's line."""
    mapping = load_mapping("character_creator")
    print("\nCMU mapping (character_creator): worst bone, max |length - median| / median; left hand to the blade line")
    for name in ("002_07", "002_08", "002_09", "002_05"):
        path = shared / "real-strikes" / "cmu-swordplay" / f"{name}.bvh"
        if not path.exists():
            continue
        out = map_bvh(read_bvh(path), mapping)
        pos = out.joint_pos
        spread = {JOINTS[j]: float(np.abs(L - np.median(L)).max() / np.median(L))
                  for j in range(2, len(JOINTS)) for L in [np.linalg.norm(pos[:, j] - pos[:, PARENTS[j]], axis=1)]}
        worst = max(spread, key=spread.get)
        hand = pos[:, JOINTS.index("right_hand")]
        rel = pos[:, JOINTS.index("left_hand")] - hand
        blade = (out.sword[:, 0] - out.sword[:, 1]) / np.linalg.norm(out.sword[:, 0] - out.sword[:, 1], axis=1, keepdims=True)
        along = np.sum(rel * blade, axis=1)
        off = np.linalg.norm(rel - along[:, None] * blade, axis=1)
        near = np.linalg.norm(rel, axis=1) < 0.2
        hilt = np.linalg.norm(out.sword[:, 1] - hand, axis=1)
        print(f"  {name}: worst bone {worst} {100 * spread[worst]:.2f} %; hilt to right hand {hilt.min():.4f}..{hilt.max():.4f} m; "
              f"hands together {near.mean():.0%} of frames, there the left hand {np.median(off[near]) if near.any() else float('nan'):.3f} m "
              f"off the blade line, {np.median(along[near]) if near.any() else float('nan'):.3f} m up it")


def print_segments(streams) -> None:
    print("\nproposed strikes on the real clips (start s, length s, class)")
    for s in streams:
        rows = [f"{a / s.fps:.2f}+{(b - a) / s.fps:.2f} {CLASSES[k]}" for a, b, k in zip(s.segments["start"], s.segments["stop"], s.segments["label"])]
        print(f"  {s.name}: {len(rows)}: " + ", ".join(rows))


def print_agreement(streams) -> None:
    tot = np.zeros(5, int)
    for s in streams:
        a = agreement(s)
        tot += [a.takes, a.found, a.same_class, a.proposed, a.unmatched]
    print(f"\nsegmenter on the virtual players: {tot[1]}/{tot[0]} takes found ({tot[1] / tot[0]:.1%}), "
          f"{tot[2]}/{tot[1]} of them with the take's class ({tot[2] / max(tot[1], 1):.1%}); "
          f"{tot[4]} of {tot[3]} proposals outside every take (wind-ups, recoveries)")


def plot(result: dict, virt, real, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    names = list(MEASURES) + list(REST_MEASURES) + list(STREAM_MEASURES)
    cols = 5
    rows = -(-(len(names) + 1) // cols)  # every measure, then the speed profile
    fig, axs = plt.subplots(rows, cols, figsize=(13, 2.4 * rows))
    for ax in axs.flat[len(names) + 1:]:
        ax.set_visible(False)
    for ax, m in zip(axs.flat, names):
        data = [virt.values(m), real.values(m)]
        ax.boxplot(data, whis=(5, 95), widths=0.6, showfliers=False)
        for i, d in enumerate(data):
            ax.plot(np.full(len(d), i + 1) + np.random.default_rng(0).uniform(-0.2, 0.2, len(d)), d, ".", ms=2,
                    alpha=0.25 if i == 0 else 0.8, color="tab:blue" if i == 0 else "tab:red")
        ax.set_xticks([1, 2], ["virtual", "real"])
        ax.set_title(f"{m} ({UNITS[m]})" if UNITS[m] else m, fontsize=9, color="black" if result[m]["overlap"] else "red")
        ax.tick_params(labelsize=8)
    ax = axs.flat[len(names)]
    x = np.linspace(0, 1, speed_profiles(virt).shape[1])
    for table, colour, label in ((virt, "tab:blue", "virtual"), (real, "tab:red", "real")):
        p = speed_profiles(table)
        q1, med, q3 = np.percentile(p, [25, 50, 75], axis=0)
        ax.fill_between(x, q1, q3, color=colour, alpha=0.2)
        ax.plot(x, med, color=colour, label=label)
    ax.set_title("tip speed / peak over the strike", fontsize=9)
    ax.set_xlabel("progress", fontsize=8)
    ax.legend(fontsize=7)
    ax.tick_params(labelsize=8)
    fig.suptitle("virtual player (sample recipe) vs real strikes (CMU swordplay + Bandai Namco slash): boxes 25-75 %, whiskers 5-95 %", fontsize=9)
    fig.tight_layout()
    path = out / "virtual-player-calibration.png"
    fig.savefig(path, dpi=60)
    print(f"\nwrote {path}")


def plot_segments(streams, out: Path) -> None:
    """The tip's path in the player's view for every proposed real strike (grey: 0.3 s before)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from collector.strike_segments import tip_in_view

    cells = [(s, row, tip) for s in streams for tip in [tip_in_view(s)] for row in s.segments]
    cols = 8
    rows = -(-len(cells) // cols)
    fig, axs = plt.subplots(rows, cols, figsize=(1.6 * cols, 1.7 * rows), squeeze=False)
    for ax in axs.flat:
        ax.axis("off")
    for ax, (s, row, tip) in zip(axs.flat, cells):
        a, b = int(row["start"]), int(row["stop"])
        pre = tip[max(0, a - int(0.3 * s.fps)):a + 1]
        ax.plot(pre[:, 0], pre[:, 1], color="0.7", lw=1)
        ax.plot(tip[a:b, 0], tip[a:b, 1], color="tab:red", lw=1.2)
        ax.annotate("", tip[b - 1, :2], tip[b - 3, :2], arrowprops={"arrowstyle": "->", "color": "tab:red"})
        ax.plot(0, 0, "k.", ms=3)
        ax.set_xlim(-1.6, 1.6)
        ax.set_ylim(-1.6, 1.4)
        ax.set_aspect("equal")
        ax.set_title(f"{s.name[:10]} {a / s.fps:.1f}s\n{CLASSES[int(row['label'])]}", fontsize=7)
    fig.suptitle("proposed real strikes: the blade tip in the player's view (x right, y up; dot: the eyes)", fontsize=8)
    fig.tight_layout()
    path = out / "real-strike-segments.png"
    fig.savefig(path, dpi=50)
    print(f"wrote {path}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--shared", default=str(SHARED), help="the shared data folder (default ../shared/data)")
    ap.add_argument("--recipe", help="a sample recipe (default: the embedded sample's)")
    ap.add_argument("--plots", metavar="DIR", help="write the calibration PNG here")
    args = ap.parse_args()
    shared = Path(args.shared)
    real_s = real_streams(shared)
    if not real_s:
        print(f"no real clips under {shared} ({', '.join(c for c, _ in REAL_CLIPS)}); nothing to compare")
        return 0
    virt_s = virtual_streams(args.recipe)
    real, virt = table_of(real_s), table_of(virt_s, takes_only=True)
    result = compare(virt, real)
    print(f"real: {len(real_s)} clips, {real.n_strikes} strikes; virtual: {len(virt_s)} players, {virt.n_strikes} strikes\n")
    print_table(result)
    print_mapping_checks(shared)
    print_segments(real_s)
    print_agreement(virt_s)
    if args.plots:
        plot(result, virt, real, Path(args.plots))
        plot_segments(real_s, Path(args.plots))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
