"""``usb``: which VR hardware is plugged in, found with pyusb by vendor id.

Not a pose source: the Devices panel (and ``touche devices``) lists connected headsets,
lighthouses and controllers' dongles so that a user can tell why SteamVR does not see one
(unplugged, or plugged in but SteamVR not running). Like pyusb, the libusb backend is passed in
(``backend=``); ``get_backend()`` returns ``None`` when pyusb or libusb-1.0 is missing.
"""

from __future__ import annotations

from dataclasses import dataclass

DESCRIPTION = "lists connected VR hardware by USB vendor id (pyusb)"

# USB vendor ids of VR makers. Generic vendors (Microsoft, HP, Samsung for WMR headsets) are
# left out: their ids cover far more than VR hardware.
VR_VENDORS = {
    0x28DE: "Valve",
    0x0BB4: "HTC",
    0x2833: "Oculus / Meta",
    0x2D40: "Pico",
    0x35BD: "Bigscreen",
    0x2C3F: "Varjo",
}
# A few well-known products, to name them (the vendor id alone decides what is listed).
KNOWN_PRODUCTS = {
    (0x28DE, 0x2000): "Valve Index headset (HMD)",
    (0x28DE, 0x2101): "Watchman dongle (controller radio)",
    (0x28DE, 0x2300): "Valve Index headset (Lighthouse FPGA)",
    (0x28DE, 0x2012): "Valve Index controller",
    (0x0BB4, 0x2C87): "HTC Vive headset",
    (0x0BB4, 0x0306): "HTC Vive Pro headset",
    (0x2833, 0x0186): "Meta Quest (Link)",
    (0x2833, 0x0183): "Meta Quest (Link)",
    (0x2833, 0x0137): "Meta Quest (Link, ADB)",
}
_STATE = {"reason": ""}  # why the SDK is unavailable, set when it is looked up


@dataclass(frozen=True)
class UsbVrDevice:
    vendor_id: int
    product_id: int
    vendor: str
    product: str
    bus: int | None
    address: int | None

    def __str__(self) -> str:
        where = f"bus {self.bus} address {self.address}" if self.bus is not None else "bus ?"
        return f"{self.vendor_id:04x}:{self.product_id:04x} {self.vendor}: {self.product} ({where})"


def get_backend():
    """The default libusb backend of pyusb, or ``None`` (see :func:`unavailable_reason`)."""
    try:
        import usb.core  # noqa: F401
        from usb.backend import libusb1
    except ImportError as e:
        _STATE["reason"] = f"pyusb is not installed ({e})"
        return None
    backend = libusb1.get_backend()
    if backend is None:
        _STATE["reason"] = "libusb-1.0 was not found (install libusb-1.0-0)"
    return backend


def unavailable_reason() -> str:
    get_backend()
    return _STATE["reason"]


def _product_string(dev) -> str:
    try:
        return str(dev.product or "")
    except Exception:
        return ""


def list_vr_devices(backend=None) -> list[UsbVrDevice]:
    """Connected USB devices from VR vendors, found through ``backend`` (default libusb)."""
    import usb.core

    backend = backend if backend is not None else get_backend()
    if backend is None:
        return []
    found = []
    for dev in usb.core.find(find_all=True, backend=backend,
                             custom_match=lambda d: d.idVendor in VR_VENDORS):
        vid, pid = int(dev.idVendor), int(dev.idProduct)
        product = KNOWN_PRODUCTS.get((vid, pid)) or _product_string(dev) or "unknown product"
        found.append(UsbVrDevice(vid, pid, VR_VENDORS[vid], product, dev.bus, dev.address))
    return sorted(found, key=lambda d: (d.vendor_id, d.product_id, d.bus or 0, d.address or 0))


def explain(devices: list[UsbVrDevice], steamvr_sees_hmd: bool | None = None) -> str:
    """One line for the Devices panel: what is plugged in and what that means."""
    if not devices:
        return "no VR hardware found on USB: check the headset's cable and power (link box)"
    names = "; ".join(str(d) for d in devices)
    if steamvr_sees_hmd is False:
        return f"found on USB: {names}. The hardware is plugged in: start SteamVR (or restart it)"
    return f"found on USB: {names}"
