"""``touche label FILE.h5``: the Label page alone, on a gestures or mocap file."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("label", help="inspect, correct and quality-check a dataset (the Label page alone)",
                       description=__doc__)
    p.add_argument("file", nargs="?", help="a .h5 dataset of schema v1 (or open one from File > Open)")
    p.add_argument("--no-3d", action="store_true", help="leave the 3D view out (no OpenGL needed)")
    p.add_argument("--screenshot", metavar="PNG", help="render the window once to PNG and quit")
    p.add_argument("--size", metavar="WxH", help="the window's size (default: fit the screen)")
    p.set_defaults(func=run)


def run(args) -> int:
    from studio.commands.app import run as run_app

    return run_app(args, pages=("Label",))
