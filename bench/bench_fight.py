"""Per-frame cost of the fight loop, part by part, and the headless real-time factor.

    .venv/bin/python bench/bench_fight.py --run RUN --mocap MOCAP.h5 [--preset D] [--seconds 60]
    .venv/bin/python bench/bench_fight.py --gesture-run RUN --defence-run RUN --mocap MOCAP.h5

1. **headless**: ``play.model.Play`` with the sparring virtual player, no video (the source,
   the step, the event log in memory, the stats): fight seconds / wall seconds. Target >= 50x.
2. **whole step**: a fresh ``Fight`` stepped on the same player's poses (recorded from run 1),
   each ``Fight.step`` timed: median, mean, 99th percentile, and the median of the frames that
   compute an animation keyframe (every third). Target: median <= 500 µs.
3. **parts**: the same again with each part's call timed: recogniser (``GestureRecognizer.update``),
   planner (``BehaviourPlanner.update``), synthesis (``DefenceSynthesizer.step``), blending
   (``blend_poses`` during fades and the 90 Hz interpolation ``pose_at``), collision
   (``CollisionDetector.step``); µs per 90 Hz frame (their total over the frames) and per call.
4. **baselines**, in the same process on the same input: the recogniser alone frame by frame,
   and the defence network alone (``DefenceSynthesizer.step`` at 30 fps on the same blades).

Each measurement is the best of ``--repeats`` runs (3), as the other benches do: the machine is
shared. Prints numbers and ratios; asserts nothing.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import touche.runtime.animation as animation
from play.model import Play, PlaySpec
from touche.runtime.fight import Fight
from touche.runtime.recognizer import GestureRecognizer
from touche.runtime.synthesis import DefenceNetwork, DefenceSynthesizer


class Timer:
    """Wraps callables to add up their time."""

    def __init__(self) -> None:
        self.total: dict[str, float] = {}
        self.calls: dict[str, int] = {}

    def wrap(self, name: str, fn):
        self.total.setdefault(name, 0.0)
        self.calls.setdefault(name, 0)

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.total[name] += time.perf_counter() - t0
                self.calls[name] += 1

        return timed


def headless(spec: PlaySpec) -> tuple[float, float, np.ndarray, int]:
    """(realtime factor, wall s, the player's poses (N, 3, 7), frames) of one headless fight."""
    play = Play.from_spec(spec)
    t0 = time.perf_counter()
    while play.step() is not None:
        pass
    wall = time.perf_counter() - t0
    rec_spec = PlaySpec(**{**spec.to_dict(), "record": True})
    replay = Play.from_spec(rec_spec)  # the same fight again, recorded, for the player's poses
    replay.run()
    rec = replay.recording()
    poses = np.stack([rec["player/head"], rec["player/left"], rec["player/right"]], axis=1).astype(np.float64)
    return play.fight.t / wall, wall, poses, play.fight.frame


def whole_steps(spec: PlaySpec, poses: np.ndarray) -> np.ndarray:
    fight = _fight(spec)
    out = np.empty(len(poses))
    for i, p in enumerate(poses):
        t0 = time.perf_counter()
        fight.step(p[0], p[1], p[2])
        out[i] = time.perf_counter() - t0
    return out * 1e6


def parts(spec: PlaySpec, poses: np.ndarray) -> Timer:
    fight = _fight(spec)
    tm = Timer()
    fight.recognizer.update = tm.wrap("recogniser", fight.recognizer.update)
    fight.planner.update = tm.wrap("planner", fight.planner.update)
    fight.collision.step = tm.wrap("collision", fight.collision.step)
    blend = animation.blend_poses
    animation.blend_poses = tm.wrap("blending", blend)
    try:
        first = True
        for p in poses:
            fight.step(p[0], p[1], p[2])
            if first:  # the animator exists after the first frame
                a = fight.animator
                a.pose_at = tm.wrap("interpolation", a.pose_at)
                if a.synth is not None:
                    a.synth.step = tm.wrap("synthesis", a.synth.step)
                first = False
    finally:
        animation.blend_poses = blend
    return tm


def _fight(spec: PlaySpec) -> Fight:
    from play.presets import load_preset

    preset = load_preset(spec.preset).with_params(**spec.params)
    config = preset.fight_config()
    return Fight.load(spec.gesture_run, spec.defence_run if config.animation == "network" else None, spec.mocap,
                      preset.planner, config, spec.seed)


def baselines(spec: PlaySpec, poses: np.ndarray) -> tuple[float, float]:
    """µs per frame of the recogniser alone, µs per call of the network alone (30 fps)."""
    rec = GestureRecognizer.load(spec.gesture_run)
    t0 = time.perf_counter()
    for p in poses:
        rec.update(p[0], p[1], p[2])
    t_rec = (time.perf_counter() - t0) / len(poses) * 1e6
    fight = _fight(spec)
    blades = []
    for p in poses[::3]:  # the blades the network sees: character space, every third frame
        if fight.placement is None:
            fight.step(p[0], p[1], p[2])
        blades.append(fight.placement.to_character(fight._player_blade(p[1], p[2])))
    net = DefenceNetwork.load(spec.defence_run)
    synth = DefenceSynthesizer(net, fight.library.guard_pose())
    t0 = time.perf_counter()
    for b in blades:
        synth.step(b)
    return t_rec, (time.perf_counter() - t0) / len(blades) * 1e6


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", help="a run folder holding both gesture and defence bundles")
    ap.add_argument("--gesture-run")
    ap.add_argument("--defence-run")
    ap.add_argument("--mocap", required=True)
    ap.add_argument("--preset", default="D")
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=3, help="best of this many runs of each measurement")
    args = ap.parse_args()
    g, d = args.gesture_run or args.run, args.defence_run or args.run
    if not g or not d:
        ap.error("give --run, or --gesture-run and --defence-run")
    spec = PlaySpec(gesture_run=g, defence_run=d, mocap=args.mocap, preset=args.preset, seconds=args.seconds, seed=args.seed)
    _fight(spec).step(*np.tile([0, 1.6, 0, 0, 0, 0, 1.0], (3, 1)))  # compile the numba kernels before timing

    runs = [headless(spec) for _ in range(args.repeats)]
    rtf, wall, poses, n = max(runs, key=lambda r: r[0])
    print(f"preset {args.preset}, {args.seconds:g} s fight ({n} frames at 90 Hz), sparring virtual player, seed {args.seed}; "
          f"best of {args.repeats} runs (the machine is shared)")
    print(f"headless (source + step + events + stats, no video): {wall:.2f} s wall, real-time factor {rtf:.1f}x (target >= 50x); "
          f"all runs {', '.join(f'{r[0]:.1f}x' for r in runs)}")
    steps = min((whole_steps(spec, poses) for _ in range(args.repeats)), key=np.median)
    tick = steps[::3]
    print(f"whole step: median {np.median(steps):.0f} µs (target <= 500), mean {steps.mean():.0f}, "
          f"p99 {np.percentile(steps, 99):.0f}, keyframe frames median {np.median(tick):.0f}, "
          f"others {np.median(np.delete(steps, np.s_[::3])):.0f}")
    tm = parts(spec, poses)
    print("parts, µs per 90 Hz frame (µs per call, calls):")
    for name in ("recogniser", "planner", "synthesis", "blending", "interpolation", "collision"):
        if name in tm.total:
            total, calls = tm.total[name], tm.calls[name]
            per_call = total / calls * 1e6 if calls else 0.0
            print(f"  {name:14s} {total / len(poses) * 1e6:7.1f}   ({per_call:6.1f} µs × {calls})")
    t_rec, t_net = (min(v) for v in zip(*(baselines(spec, poses) for _ in range(args.repeats))))
    print(f"baselines: recogniser alone {t_rec:.1f} µs/frame; network alone {t_net:.1f} µs per 30 fps step "
          f"({t_net / 3:.1f} µs per 90 Hz frame)")
    m = steps.mean()
    print(f"ratios: mean step / recogniser alone {m / t_rec:.1f}x; mean step / (recogniser + network per frame) "
          f"{m / (t_rec + t_net / 3):.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
