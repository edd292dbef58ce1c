"""``touche devices``: the recording backends with their availability, and VR hardware on USB."""

from __future__ import annotations

import json


def register(sub) -> None:
    p = sub.add_parser("devices", help="list device backends and connected VR hardware", description=__doc__)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    from collector.devices import available_backends
    from collector.devices import usb as usb_mod

    backends = available_backends()
    backend = usb_mod.get_backend()
    found = usb_mod.list_vr_devices(backend) if backend is not None else []
    if args.json:
        print(json.dumps({
            "backends": [{"name": b.name, "available": b.available, "reason": b.reason} for b in backends],
            "usb": {"available": backend is not None, "reason": usb_mod.unavailable_reason() if backend is None else "",
                    "devices": [str(d) for d in found]},
        }, indent=2))
        return 0
    for b in backends:
        state = "available" if b.available else f"unavailable: {b.reason}"
        print(f"  {b.name:<10} {state}" + (f"  ({b.description})" if b.description else ""))
    if backend is None:
        print(f"  usb        cannot list VR hardware: {usb_mod.unavailable_reason()}")
    else:
        print(f"  usb        {usb_mod.explain(found)}")
    return 0
