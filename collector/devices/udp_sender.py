"""A small UDP/OSC pose sender for testing the ``udp`` backend (stands in for a game engine).

    python -m collector.devices.udp_sender --port 27015 --seconds 10            # live, 90 Hz
    python -m collector.devices.udp_sender --port 27015 --frames 300 --rate 0 \\
        --drop 0.05 --reorder 0.05 --seed 1 --report                           # lossy, fast

It streams a virtual player (prompted with a random class every ~2.5 s) to HOST:PORT,
loopback by default. ``--drop`` leaves packets out, ``--reorder`` swaps a packet with the next
one; ``--report`` prints a JSON line with the sequence numbers it left out and swapped, so a
test can check the receiver's counts.
"""

from __future__ import annotations

import argparse
import json
import socket
import sys
import time

import numpy as np

from collector.devices.simulated import SimulatedDevice
from collector.devices.udp import DEFAULT_PORT, encode_frame, encode_osc


def plan(n: int, drop: float, reorder: float, seed: int) -> tuple[list[int], list[int], list[int]]:
    """(order of sequence numbers to send, dropped, reordered)."""
    rng = np.random.default_rng(seed)
    seqs = [s for s in range(n) if rng.random() >= drop]
    dropped = sorted(set(range(n)) - set(seqs))
    reordered = []
    i = 0
    while i < len(seqs) - 1:
        if rng.random() < reorder:
            seqs[i], seqs[i + 1] = seqs[i + 1], seqs[i]
            reordered.append(seqs[i + 1])  # the older one arrives second
            i += 2
        else:
            i += 1
    return seqs, dropped, reordered


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m collector.devices.udp_sender", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=DEFAULT_PORT)
    p.add_argument("--rate", type=float, default=90.0, help="frames per second; 0 sends as fast as possible")
    p.add_argument("--frames", type=int, default=None, help="number of frames (default: --seconds × rate)")
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--drop", type=float, default=0.0)
    p.add_argument("--reorder", type=float, default=0.0)
    p.add_argument("--osc", action="store_true", help="send OSC messages instead of the binary format")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--report", action="store_true")
    args = p.parse_args(argv)
    fps = args.rate if args.rate > 0 else 90.0
    n = args.frames if args.frames is not None else int(round(args.seconds * fps))
    order, dropped, reordered = plan(n, args.drop, args.reorder, args.seed)
    player = SimulatedDevice(seed=args.seed)
    rng = np.random.default_rng(args.seed + 1)
    ts = np.arange(n) / fps
    for t in np.arange(0.5, ts[-1] + 1e-9 if n else 0, 2.5):
        player.prompt(int(rng.integers(1, 9)), float(t))
    poses, tracked, button = player.read_many(ts) if n else (np.zeros((0, 3, 7)), None, None)
    encode = encode_osc if args.osc else encode_frame
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    t0 = time.monotonic()
    try:
        for k, seq in enumerate(order):
            if args.rate > 0:
                delay = t0 + k / args.rate - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            sock.sendto(encode(seq, t0 + ts[seq], poses[seq], tracked[seq], bool(button[seq])), (args.host, args.port))
    finally:
        sock.close()
    if args.report:
        print(json.dumps({"sent": len(order), "dropped": dropped, "reordered": reordered}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
