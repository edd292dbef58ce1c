"""Device backends behind one small protocol (:mod:`collector.devices.base`).

One module per SDK, each with ``get_backend()`` (the device class, or ``None`` when its SDK or
device is missing) and ``unavailable_reason()`` (why not, in words). Importing this package
never imports an SDK: backends are looked up by name when asked for.
"""

from __future__ import annotations

import importlib
from typing import Any

from collector.devices.base import BackendInfo, DeviceLost, DeviceUnavailable, Sample

# name -> module; the order is the device picker's
BACKENDS = {
    "simulated": "collector.devices.simulated",
    "replay": "collector.devices.replay",
    "udp": "collector.devices.udp",
    "openvr": "collector.devices.openvr",
    "hid": "collector.devices.hid",
}
# Not a pose source: lists connected VR hardware (``collector.devices.usb``).
TOOLS = {"usb": "collector.devices.usb"}

__all__ = ["BACKENDS", "BackendInfo", "DeviceLost", "DeviceUnavailable", "Sample", "available_backends",
           "backend_info", "open_device"]


def _module(name: str):
    if name not in BACKENDS and name not in TOOLS:
        raise DeviceUnavailable(f"unknown device backend {name!r}; backends are {', '.join(BACKENDS)}")
    return importlib.import_module(BACKENDS.get(name) or TOOLS[name])


def backend_info(name: str) -> BackendInfo:
    try:
        mod = _module(name)
    except ImportError as e:  # a backend module itself failed to import: report, do not crash
        return BackendInfo(name, False, f"cannot load the backend ({e})")
    cls = mod.get_backend()
    reason = "" if cls is not None else (mod.unavailable_reason() or "not available")
    return BackendInfo(name, cls is not None, reason, getattr(mod, "DESCRIPTION", ""))


def available_backends() -> list[BackendInfo]:
    """Every pose source with its availability and the reason when it cannot be used."""
    return [backend_info(name) for name in BACKENDS]


def open_device(name: str, **options: Any):
    """A new (not yet opened) device of backend ``name``; raises ``DeviceUnavailable`` with the reason."""
    mod = _module(name)
    cls = mod.get_backend()
    if cls is None:
        raise DeviceUnavailable(f"device backend {name!r} is unavailable: {mod.unavailable_reason()}")
    return cls(**options)
