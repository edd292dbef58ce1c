"""``touche play``: run the interactive fight headless, or play a recorded one back.

    touche play --gesture-run RUN --defence-run RUN --mocap MOCAP.h5 --player simulated --preset D \\
                --seconds 60 --seed 0 --log events.jsonl --stats stats.json [--record fight.h5] \\
                [--video fight.mp4 --view player|side]
    touche play --run RUN ...      # RUN holds both bundles (touche train all) and names its mocap file
    touche play --replay fight.h5 [--video fight.mp4] [--stats stats.json] [--log events.jsonl]

Players: ``simulated`` (or ``sparring``: the virtual player striking at random and parrying),
``replay:FILE.h5[:STREAM]`` (a recorded gestures stream, or the player of a fight file),
``udp:PORT`` (a game engine, live), ``openvr`` (live). Presets: A, D, C or a preset JSON file;
``--attack-rate`` etc. override its parameters. No output may be one of the inputs;
``--record`` and ``--video`` refuse an existing file unless ``--overwrite``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from touche import ToucheError

PARAMS = (("attack_rate", "attack-rate", "RandomTimer: attacks per second of Defend"),
          ("p_counter", "p-counter", "probability of a counterattack when a strike of the player ends"),
          ("reaction_time", "reaction-time", "mean delay of a counterattack (s)"),
          ("p_abort", "p-abort", "probability of aborting an attack when the player strikes"),
          ("close_distance", "close-distance", "IsClose: distance to the player at which the approach ends (m)"))


def register(sub) -> None:
    p = sub.add_parser("play", help="run the interactive fight headless, or replay a recorded fight",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    models = p.add_argument_group("models")
    models.add_argument("--run", help="a run folder holding both the gesture and the defence bundle")
    models.add_argument("--gesture-run", help="run folder of the gesture recogniser")
    models.add_argument("--defence-run", help="run folder of the defence model")
    models.add_argument("--mocap", help="mocap .h5 with the attack (and walk, idle) clips (default with --run: the mocap a train-all run trained on)")
    fight = p.add_argument_group("the fight")
    fight.add_argument("--player", default="simulated", help="simulated | sparring | replay:FILE.h5[:STREAM] | udp:PORT | openvr")
    fight.add_argument("--preset", default="D", help="A, D, C or a preset JSON file (default D)")
    for key, flag, text in PARAMS:
        fight.add_argument(f"--{flag}", dest=key, type=float, help=f"override: {text}")
    fight.add_argument("--seconds", type=float, default=60.0, help="fight length (default 60; replays end with their stream)")
    fight.add_argument("--seed", type=int, default=0)
    fight.add_argument("--strike-rate", type=float, help="sparring player: strikes per second while free (default 1.0)")
    fight.add_argument("--parry", type=float, help="sparring player: probability of parrying an attack (default 0.7)")
    fight.add_argument("--realtime", action="store_true", help="run at the wall clock (live sources always do)")
    out = p.add_argument_group("outputs")
    out.add_argument("--log", help="every event as JSON lines")
    out.add_argument("--stats", help="the fight's statistics as JSON")
    out.add_argument("--record", help="the whole fight as a fight file (.h5)")
    out.add_argument("--video", help="an MP4 of the fight (no display needed)")
    out.add_argument("--view", default="player", choices=("player", "side"), help="video camera (default player)")
    out.add_argument("--video-fps", type=float, default=30.0, help="video frame rate: 30, 45 or 90 (default 30)")
    out.add_argument("--overwrite", action="store_true", help="replace an existing --record or --video file")
    out.add_argument("--replay", metavar="FIGHT.h5", help="play a recorded fight back instead (stats, log, video)")
    out.add_argument("--quiet", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    if args.replay:
        return _replay(args)
    from play.model import Play, PlaySpec
    from play.runs import find_runs, run_mocap

    gesture, defence = find_runs(args.run, args.gesture_run, args.defence_run)
    if not args.mocap and args.run:
        found = run_mocap(args.run)  # a train-all run remembers the mocap file it trained on
        args.mocap = str(found) if found else None
    if not args.mocap:
        raise ToucheError("--mocap MOCAP.h5 is needed (the character's attack, walk and idle clips)")
    inputs = _inputs(gesture, defence, args.mocap, args.player)
    _check_outputs(args, inputs)
    sparring = {k: v for k, v in (("strike_rate", args.strike_rate), ("p_parry", args.parry)) if v is not None}
    spec = PlaySpec(gesture_run=str(gesture), defence_run=str(defence) if defence else None, mocap=args.mocap,
                    player=args.player, preset=args.preset, seed=args.seed, seconds=args.seconds, log=args.log,
                    params={k: getattr(args, k) for k, _, _ in PARAMS if getattr(args, k) is not None},
                    record=bool(args.record or args.video), realtime=True if args.realtime else None, sparring=sparring)
    play = Play.from_spec(spec)
    if not args.quiet:
        p = play.preset
        print(f"preset {p.name} ({p.animation}): {json.dumps(play.fight.params.to_dict())}; player {args.player}; "
              f"{args.seconds:g} s, seed {args.seed}", flush=True)
    stats = play.run()
    if args.record:
        play.save_recording(args.record)
        _say(args, f"fight recorded to {args.record}")
    _outputs(args, stats, play.recording if args.video else None)
    return 0


def _inputs(gesture: Path, defence: Path | None, mocap: str, player: str) -> list[Path]:
    files = [Path(mocap)]
    for run, name in ((gesture, "gesture"), (defence, "defence")):
        if run is not None:
            files += [run / f"{name}.json", run / f"{name}.safetensors"]
    if player.startswith("replay:"):
        files.append(Path(player[len("replay:"):].split(":", maxsplit=1)[0]))
    return files


def _check_outputs(args, inputs: list[Path]) -> None:
    """No output is an input; --record and --video do not replace a file without --overwrite."""
    ins = {p.resolve() for p in inputs}
    outs = []
    for flag in ("log", "stats", "record", "video"):
        value = getattr(args, flag, None)
        if not value:
            continue
        path = Path(value)
        if path.resolve() in ins:
            raise ToucheError(f"--{flag} {value}: is one of the inputs; choose another file")
        if path.resolve() in outs:
            raise ToucheError(f"--{flag} {value}: is already another output")
        if flag in ("record", "video") and path.exists() and not args.overwrite:
            raise ToucheError(f"--{flag} {value}: already exists (pass --overwrite to replace it)")
        outs.append(path.resolve())
    for path in outs:
        path.parent.mkdir(parents=True, exist_ok=True)


def _replay(args) -> int:
    from play.replay import FightReplay

    _check_outputs(args, [Path(args.replay)])
    replay = FightReplay.open(args.replay)
    rec, stats = replay.recording, replay.stats
    if not args.quiet:
        print(f"{args.replay}: {rec.n_frames} frames ({rec.duration:.1f} s), preset {rec.preset.get('name')}, "
              f"seed {rec.seed}, player {rec.source.get('player')}", flush=True)
    if args.log:
        replay.write_log(args.log)
        _say(args, f"events written to {args.log}")
    _outputs(args, stats, lambda: rec)
    return 0


def _outputs(args, stats: dict, recording) -> None:
    """The report line, ``--stats`` and ``--video`` (of ``recording()``), for a fight or a replay."""
    _report(stats, args.quiet)
    if args.stats:
        from touche.runtime.bundle import write_json

        write_json(args.stats, stats)
    if args.video:
        _video(recording(), args)


def _video(rec, args) -> None:
    from play.video import render_video

    t0 = time.perf_counter()
    out = render_video(rec, args.video, view=args.view, fps=args.video_fps)
    _say(args, f"video {out['path']}: {out['frames']} frames at {out['fps']:g} fps from the {out['view']} view "
               f"in {time.perf_counter() - t0:.1f} s")


def _report(stats: dict, quiet: bool) -> None:
    if quiet:
        return
    br = stats["block_rate"]
    print(f"strikes {stats['player_strikes']} (blocked {stats['blocked']}, hits {stats['player_hits']}, "
          f"block rate {'-' if br is None else f'{br:.0%}'} of {stats['reached']} that reached); "
          f"character attacks {stats['attacks']} (counters {stats['counters']}, aborted {stats['aborts']}, "
          f"hits {stats['character_hits']}); {stats['frames']} frames, {stats['realtime_factor'] or '-'}x real time",
          flush=True)


def _say(args, text: str) -> None:
    if not args.quiet:
        print(text, file=sys.stdout, flush=True)
