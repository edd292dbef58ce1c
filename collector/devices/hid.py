"""``hid``: a USB button box or foot pedal, read with hidapi, as the gesture button.

For setups where the controller's button is not available: the poses still come from another
backend, and :class:`HidButton` wraps that backend, replacing its button by one bit of the HID
input reports. Which bit is the button is configurable (``byte``, ``bit``, ``invert``;
``touche record --hid-button VID:PID[:BYTE.BIT]``). Each read drains the pending reports
without blocking; a read error (unplugged) raises ``DeviceLost``.

``hidapi`` (module ``hid``) is imported only when the backend is asked for; a missing or
unloadable hidapi makes it unavailable with the reason.
"""

from __future__ import annotations

import re
from typing import Any

from collector.devices.base import DeviceLost, DeviceUnavailable, Sample

DESCRIPTION = "a HID button box or foot pedal as the gesture button (with another pose source)"
_STATE = {"reason": ""}  # why the SDK is unavailable, set when it is looked up


def _hid_module():
    try:
        import hid  # hidapi
    except ImportError as e:
        _STATE["reason"] = f"hidapi is not installed or cannot load libhidapi ({e})"
        return None
    if not hasattr(hid, "enumerate"):
        _STATE["reason"] = "the installed 'hid' module is not hidapi (no hid.enumerate)"
        return None
    return hid


def get_backend() -> type[HidButton] | None:
    return HidButton if _hid_module() is not None else None


def unavailable_reason() -> str:
    _hid_module()
    return _STATE["reason"]


def parse_button_spec(spec: str) -> dict[str, Any]:
    """``VID:PID[:BYTE.BIT]`` (hex ids) -> keyword arguments of :class:`HidButton`."""
    m = re.fullmatch(r"([0-9a-fA-F]{1,4}):([0-9a-fA-F]{1,4})(?::(\d+)\.(\d))?(!)?", spec.strip())
    if not m:
        raise DeviceUnavailable(f"HID button {spec!r} must look like VID:PID or VID:PID:BYTE.BIT (hex ids, e.g. 05f3:00ff:0.1)")
    vid, pid, byte, bit, inv = m.groups()
    return {"vendor_id": int(vid, 16), "product_id": int(pid, 16), "byte": int(byte or 0), "bit": int(bit or 0),
            "invert": bool(inv)}


def list_hid_devices(hid_module=None) -> list[dict[str, Any]]:
    """Every HID device hidapi sees: vendor/product ids, names, path."""
    hid = hid_module or _hid_module()
    if hid is None:
        return []
    out = []
    for d in hid.enumerate(0, 0):
        out.append({
            "vendor_id": int(d.get("vendor_id", 0)), "product_id": int(d.get("product_id", 0)),
            "manufacturer": d.get("manufacturer_string") or "", "product": d.get("product_string") or "",
            "path": d.get("path", b""),
        })
    return out


class HidButton:
    """Wraps a pose device; the gesture button comes from bit ``bit`` of byte ``byte`` of HID reports."""

    name = "hid"
    read_many = None  # never the wrapped device's fast path: it would bypass the HID button

    def __init__(self, inner=None, *, vendor_id: int, product_id: int, byte: int = 0, bit: int = 0,
                 invert: bool = False, hid_module=None, report_size: int = 64, max_reports: int = 256) -> None:
        if not 0 <= bit <= 7:
            raise DeviceUnavailable(f"HID button bit must be 0..7, not {bit}")
        self.inner = inner
        self.vendor_id, self.product_id = int(vendor_id), int(product_id)
        self.byte, self.bit, self.invert = int(byte), int(bit), bool(invert)
        self._hid = hid_module
        self.report_size = report_size
        self.max_reports = max_reports
        self._dev = None
        self.pressed = False
        if inner is not None:
            self.name = f"{getattr(inner, 'name', 'device')}+hid"

    @property
    def ids(self) -> str:
        return f"{self.vendor_id:04x}:{self.product_id:04x}"

    def open(self) -> None:
        hid = self._hid or _hid_module()
        if hid is None:
            raise DeviceUnavailable(f"HID button {self.ids}: {_STATE['reason']}")
        if not any(d.get("vendor_id") == self.vendor_id and d.get("product_id") == self.product_id
                   for d in hid.enumerate(self.vendor_id, self.product_id)):
            raise DeviceUnavailable(f"HID button {self.ids} is not connected")
        dev = hid.device()
        try:
            dev.open(self.vendor_id, self.product_id)
            dev.set_nonblocking(1)
        except OSError as e:
            raise DeviceUnavailable(f"HID button {self.ids} cannot be opened ({e}; check udev permissions)") from None
        self._dev = dev
        if self.inner is not None:
            self.inner.open()

    def close(self) -> None:
        if self._dev is not None:
            try:
                self._dev.close()
            finally:
                self._dev = None
        if self.inner is not None:
            self.inner.close()

    def poll(self) -> bool:
        """Drain pending reports; returns the button state."""
        if self._dev is None:
            raise DeviceLost(f"HID button {self.ids} is not open")
        for _ in range(self.max_reports):
            try:
                report = self._dev.read(self.report_size)
            except (OSError, ValueError) as e:
                self._dev = None
                raise DeviceLost(f"HID button {self.ids} disconnected ({e})") from None
            if not report:
                break
            if len(report) > self.byte:
                self.pressed = bool(report[self.byte] >> self.bit & 1) != self.invert
        return self.pressed

    def read(self, t: float) -> Sample | None:
        button = self.poll()
        if self.inner is None:
            return Sample(t=t, poses=[[0, 0, 0, 0, 0, 0, 1]] * 3, tracked=[False] * 3, button=button)
        sample = self.inner.read(t)
        if sample is None:
            return None
        sample.button = button
        return sample

    def __getattr__(self, item):  # prompt / annotate / finished of the wrapped device
        inner = self.__dict__.get("inner")
        if inner is None or item.startswith("_"):
            raise AttributeError(item)
        return getattr(inner, item)
