"""``touche record``: record a prompted session headless (no window) into a gestures file.

The simulated virtual player is the default source; ``--speed max`` generates as fast as the
machine can, ``--speed realtime`` (or a factor such as ``4``) runs the 90 Hz sampler clock.
"""

from __future__ import annotations

import signal
import time

from touche import ToucheError


def register(sub) -> None:
    p = sub.add_parser("record", help="record a prompted gestures session headless", description=__doc__)
    p.add_argument("--source", default="simulated", help="device backend: simulated, replay, udp, openvr (default simulated)")
    p.add_argument("--out", required=True, help="the new .h5 gestures file")
    p.add_argument("--subject", default="s01", help="subject id (default s01)")
    p.add_argument("--height", type=float, default=1.75, help="subject height in metres (default 1.75)")
    p.add_argument("--handedness", choices=("right", "left"), default="right")
    p.add_argument("--arm-length", type=float, default=None, help="arm length in metres (default 0.44 × height)")
    p.add_argument("--notes", default="", help="free notes stored with the stream")
    p.add_argument("--reps", type=int, default=5, help="good takes per class (default 5)")
    p.add_argument("--seed", type=int, default=0, help="seed of the prompt order (and of the virtual player)")
    p.add_argument("--speed", default="realtime", help="realtime, max, or a factor such as 4 (simulated/replay)")
    p.add_argument("--blade", type=float, default=1.0, help="blade length in metres (default 1.0)")
    p.add_argument("--min-press", type=float, default=0.15, help="shorter presses are flagged TOO_SHORT (s)")
    p.add_argument("--max-press", type=float, default=3.0, help="longer presses are flagged TOO_LONG (s)")
    p.add_argument("--countdown", type=float, default=3.0, help="seconds before the first prompt")
    p.add_argument("--rest-every", type=int, default=24, help="takes between rest breaks (0: none)")
    p.add_argument("--rest", type=float, default=10.0, help="rest break length (s)")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds of stream")
    p.add_argument("--name", default=None, help="stream name (default SUBJECT_DATE_TIME)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    p.add_argument("--replay-file", default=None, help="replay: the gestures file to play back")
    p.add_argument("--replay-stream", default=None, help="replay: the stream to play (default the first)")
    p.add_argument("--udp-port", type=int, default=None, help="udp: port to listen on (default 27015)")
    p.add_argument("--udp-host", default="127.0.0.1", help="udp: address to bind (default loopback)")
    p.add_argument("--hid-button", default=None, metavar="VID:PID[:BYTE.BIT]",
                   help="use a HID button box / pedal as the gesture button (e.g. 05f3:00ff:0.0)")
    p.add_argument("--video", default=None, metavar="CAMERA", help="also record the room camera (opencv index) beside the file")
    p.add_argument("--priority", choices=("normal", "high", "realtime"), default="normal",
                   help="ask the OS to favour the sampler: high (nice -10) or realtime (SCHED_FIFO); default normal")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=run)


def _speed(text: str) -> tuple[bool, float]:
    """(realtime, factor)."""
    if text == "max":
        return False, 1.0
    if text == "realtime":
        return True, 1.0
    try:
        factor = float(text.rstrip("x"))
    except ValueError:
        raise ToucheError(f"--speed must be realtime, max or a positive factor, not {text!r}") from None
    if factor <= 0:
        raise ToucheError(f"--speed factor must be positive, not {factor}")
    return True, factor


def build_device(args):
    from collector.devices import open_device

    source = args.source
    if source == "simulated":
        dev = open_device("simulated", height_m=args.height, handedness=args.handedness, seed=args.seed,
                          blade_m=args.blade, arm_length_m=args.arm_length)
    elif source == "replay":
        if not args.replay_file:
            raise ToucheError("--source replay needs --replay-file FILE")
        dev = open_device("replay", path=args.replay_file, stream=args.replay_stream)
    elif source == "udp":
        kw = {"host": args.udp_host}
        if args.udp_port:
            kw["port"] = args.udp_port
        dev = open_device("udp", **kw)
    elif source == "hid":
        from collector.devices.hid import HidButton, parse_button_spec

        if not args.hid_button:
            raise ToucheError("--source hid needs --hid-button VID:PID[:BYTE.BIT]")
        return HidButton(None, **parse_button_spec(args.hid_button))
    else:
        dev = open_device(source)
    if args.hid_button:
        from collector.devices.hid import HidButton, parse_button_spec

        dev = HidButton(dev, **parse_button_spec(args.hid_button))
    return dev


def check_paths_and_names(args) -> None:
    """Refuse what would fail only after a whole session: a bad stream or subject name, an
    output that is the replayed file (or the video beside it)."""
    from collector.video import video_path_for
    from touche.data.names import check_name
    from touche.data.paths import refuse_overwriting_inputs

    check_name(args.subject, "--subject")
    if args.name is not None:
        check_name(args.name, "--name")
    video = video_path_for(args.out) if args.video is not None else None
    refuse_overwriting_inputs([("--out", args.out), ("the video beside --out", video)],
                              [("--replay-file", args.replay_file)])


def run(args) -> int:
    from collector.recorder import ScaledClock, record_to_file
    from collector.session import Session, SessionConfig, Subject, flag_text

    check_paths_and_names(args)
    realtime, factor = _speed(args.speed)
    if (not realtime or factor != 1.0) and args.source not in ("simulated", "replay"):
        raise ToucheError(f"--speed {args.speed} needs a source that can go faster than live (simulated, replay), "
                          f"not {args.source}")
    config = SessionConfig(
        reps=args.reps, seed=args.seed, countdown_s=args.countdown, rest_every=args.rest_every, rest_s=args.rest,
        min_press_s=args.min_press, max_press_s=args.max_press, blade_m=args.blade,
    )
    subject = Subject(name=args.subject, height_m=args.height, handedness=args.handedness, notes=args.notes,
                      arm_length_m=args.arm_length)
    session = Session(config=config, subject=subject)
    device = build_device(args)
    if realtime and args.priority != "normal":
        from collector.sampler import raise_priority

        got = raise_priority(args.priority)
        if got != args.priority and not args.quiet:
            print(f"sampler priority: asked {args.priority}, got {got}", flush=True)
    clock = ScaledClock(factor) if factor != 1.0 else time.monotonic
    stopping = {"now": False}

    def on_signal(signum, frame):
        stopping["now"] = True

    previous = signal.signal(signal.SIGTERM, on_signal)
    video = None
    if args.video is not None:
        from collector.video import start_video_for

        video = start_video_for(args.out, args.video)
    progress = None
    if not args.quiet:
        def progress(ev):
            if ev.kind == "countdown":
                print(f"recording to {args.out} from {args.source} (Ctrl+C stops)", flush=True)
            elif ev.kind == "take" and ev.take is not None:
                k = ev.take
                flag = f"  ({flag_text(k.flags)})" if k.flags else ""
                print(f"  take {k.index + 1:3d}: class {k.label} (asked {k.prompted}) frames {k.start}-{k.stop}{flag}",
                      flush=True)
    try:
        path, stats = record_to_file(
            device, session, args.out, name=args.name, realtime=realtime, overwrite=args.overwrite,
            stop=lambda: stopping["now"], max_seconds=args.duration, clock=clock, on_event=progress,
            video=video,
        )
    finally:
        signal.signal(signal.SIGTERM, previous)
    s = stats.summary()
    good = session.good_takes
    flagged = sum(1 for k in session.takes if not k.good)
    print(f"{path}: {s['frames']:,} frames ({s['frames'] / config.fps:.1f} s), {good}/{session.total_takes} takes"
          f" done, {flagged} flagged, {s['dropped']} dropped, {s['late']} late frames")
    if realtime and s["frames"]:
        print(f"  sampler: deviation from the tick p50 {s['p50_ms']:.3f} ms, p99 {s['p99_ms']:.3f} ms, max {s['max_ms']:.3f} ms")
    return 0
