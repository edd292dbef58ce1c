"""Device backends with fake device objects: HID button, USB listing, OpenVR, replay, registry."""

from __future__ import annotations

import types

import numpy as np
import pytest
import usb.backend

from collector.devices import available_backends, backend_info, open_device
from collector.devices.base import DeviceLost, DeviceUnavailable
from collector.devices.hid import HidButton, list_hid_devices, parse_button_spec
from collector.devices.openvr import OpenVRDevice, matrix34_to_pose
from collector.devices.replay import ReplayDevice
from collector.devices.simulated import SimulatedDevice
from collector.devices.usb import explain, list_vr_devices
from collector.recorder import MemorySink, Recorder
from collector.sample import generate_stream
from collector.session import Session, SessionConfig
from touche.data import Dataset, FrameFlag, SegmentFlag


# --- registry ---------------------------------------------------------------------------------
def test_registry_reports_availability_with_reasons():
    infos = {b.name: b for b in available_backends()}
    assert list(infos) == ["simulated", "replay", "udp", "openvr", "hid"]
    assert infos["simulated"].available and infos["simulated"].reason == ""
    for info in infos.values():
        assert info.available or info.reason  # never unavailable without saying why
    try:
        import openvr  # noqa: F401
    except ImportError:
        assert not infos["openvr"].available and "openvr" in infos["openvr"].reason
        with pytest.raises(DeviceUnavailable, match="openvr package is not installed"):
            open_device("openvr")
    with pytest.raises(DeviceUnavailable, match="unknown device backend 'kinect'"):
        open_device("kinect")
    assert backend_info("usb").name == "usb"


# --- HID --------------------------------------------------------------------------------------
class FakeHidDevice:
    def __init__(self, reports):
        self.reports = list(reports)
        self.opened = None
        self.fail = False

    def open(self, vid, pid):
        self.opened = (vid, pid)

    def set_nonblocking(self, on):
        self.nonblocking = on

    def read(self, n):
        if self.fail:
            raise OSError("read error")
        return self.reports.pop(0) if self.reports else []

    def close(self):
        self.opened = None


def fake_hid(reports, present=True):
    dev = FakeHidDevice(reports)
    info = {"vendor_id": 0x05F3, "product_id": 0x00FF, "manufacturer_string": "PI Engineering",
            "product_string": "Foot pedal", "path": b"1-1:1.0"}
    mod = types.SimpleNamespace(enumerate=lambda vid=0, pid=0: [info] if present else [], device=lambda: dev)
    return mod, dev


def test_hid_button_bit_drives_the_button_of_a_pose_source():
    # reports: byte 1 bit 2 is the pedal; other bits are noise
    reports = [[0, 0b000], [0, 0b100], [], [0xFF, 0b101], [], [0, 0b001], []]
    mod, dev = fake_hid(reports)
    btn = HidButton(SimulatedDevice(seed=0), vendor_id=0x05F3, product_id=0x00FF, byte=1, bit=2, hid_module=mod)
    btn.open()
    assert dev.opened == (0x05F3, 0x00FF) and dev.nonblocking == 1
    seen = [btn.read(i / 90).button for i in range(4)]
    # read 0 drains [0,0],[0,4] -> pressed; read 1 [ff,5] -> pressed; read 2 [0,1] -> released; 3: no report
    assert seen == [True, True, False, False]
    assert btn.read_many is None  # the fast path of the wrapped device must not bypass the button
    dev.fail = True
    with pytest.raises(DeviceLost, match="05f3:00ff disconnected"):
        btn.read(1.0)
    btn.close()


def test_hid_inverted_and_missing():
    mod, _ = fake_hid([[0b1]])
    btn = HidButton(None, vendor_id=0x05F3, product_id=0x00FF, bit=0, invert=True, hid_module=mod)
    btn.open()
    s = btn.read(0.0)
    assert s.button is False and not s.tracked.any()
    mod, _ = fake_hid([], present=False)
    with pytest.raises(DeviceUnavailable, match="05f3:00ff is not connected"):
        HidButton(None, vendor_id=0x05F3, product_id=0x00FF, hid_module=mod).open()
    assert list_hid_devices(fake_hid([])[0])[0]["product"] == "Foot pedal"


def test_hid_spec_parsing():
    assert parse_button_spec("05f3:00ff:1.2") == {"vendor_id": 0x05F3, "product_id": 0xFF, "byte": 1, "bit": 2,
                                                    "invert": False}
    assert parse_button_spec("1234:abcd")["bit"] == 0
    with pytest.raises(DeviceUnavailable, match="VID:PID"):
        parse_button_spec("pedal")


def test_hid_pedal_gives_the_takes_in_a_recording():
    """A pedal pressed over frames 100-140 while a replayed stream has no button at all."""
    press = [[0, 0]] * 100 + [[0, 1]] * 40 + [[0, 0]] * 200
    mod, _ = fake_hid([r for report in press for r in (report, [])])  # one report per tick
    base = generate_stream("b", subject="b", height_m=1.7, handedness="right", reps=1, seed=1)
    silent = base.replace(button=np.zeros(base.n_frames, bool), segments=base.segments[:0],
                          label=np.zeros(base.n_frames, np.int8), progress=np.zeros(base.n_frames, np.float32))
    dev = HidButton(ReplayDevice(data=silent), vendor_id=0x05F3, product_id=0xFF, byte=1, bit=0, hid_module=mod)
    dev.open()
    sink = MemorySink()
    session = Session(config=SessionConfig(reps=1, countdown_s=0.5))
    Recorder(dev, session, sink, realtime=False).run(max_seconds=3.0)
    s = sink.to_stream("h")
    assert [(int(a), int(b)) for a, b, *_ in s.segments] == [(100, 140)]


# --- USB --------------------------------------------------------------------------------------
class _Desc:
    def __init__(self, vid, pid, bus, address):
        self.bLength, self.bDescriptorType, self.bcdUSB = 18, 1, 0x200
        self.bDeviceClass = self.bDeviceSubClass = self.bDeviceProtocol = 0
        self.bMaxPacketSize0 = 64
        self.idVendor, self.idProduct, self.bcdDevice = vid, pid, 0x100
        self.iManufacturer = self.iProduct = self.iSerialNumber = 0
        self.bNumConfigurations = 1
        self.bus, self.address, self.port_number, self.port_numbers, self.speed = bus, address, 1, (1,), 3


class FakeUsbBackend(usb.backend.IBackend):
    """pyusb's backend interface over a fixed list of device descriptors."""

    def __init__(self, devices):
        self.devices = devices

    def enumerate_devices(self):
        return iter(self.devices)

    def get_device_descriptor(self, dev):
        return dev


def test_usb_lists_vr_hardware_by_vendor():
    backend = FakeUsbBackend([_Desc(0x046D, 0xC52B, 1, 2), _Desc(0x28DE, 0x2000, 1, 5), _Desc(0x28DE, 0x2101, 1, 6),
                              _Desc(0x2833, 0x0186, 2, 3), _Desc(0x28DE, 0x9999, 3, 1)])
    found = list_vr_devices(backend)
    assert [(d.vendor_id, d.product_id) for d in found] == [(0x2833, 0x0186), (0x28DE, 0x2000), (0x28DE, 0x2101),
                                                             (0x28DE, 0x9999)]
    assert found[1].product == "Valve Index headset (HMD)" and found[1].bus == 1 and found[1].address == 5
    assert found[3].product == "unknown product"
    assert "start SteamVR" in explain(found, steamvr_sees_hmd=False)
    assert "no VR hardware" in explain(list_vr_devices(FakeUsbBackend([_Desc(0x046D, 0xC52B, 1, 2)])))


@pytest.mark.hardware
def test_real_usb_listing_when_hardware_is_attached():
    from collector.devices.usb import get_backend

    backend = get_backend()
    if backend is None:
        pytest.skip("no libusb backend")
    found = list_vr_devices(backend)
    if not found:
        pytest.skip("no VR hardware attached")
    assert all(d.vendor for d in found)


# --- OpenVR -----------------------------------------------------------------------------------
def _matrix(pose):
    from scipy.spatial.transform import Rotation

    m = np.zeros((3, 4))
    m[:, :3] = Rotation.from_quat(pose[3:]).as_matrix()
    m[:, 3] = pose[:3]
    return m.tolist()


class FakeVRSystem:
    def __init__(self, mod):
        self.mod = mod
        self.events = []
        self.connected = [True, True, True]
        self.valid = [True, True, True]
        self.poses = [np.array([0, 1.7, 0, 0, 0, 0, 1.0]), np.array([-0.2, 1.1, -0.3, 0, 0.3826834, 0, 0.9238795]),
                      np.array([0.2, 1.2, -0.3, 0.5, 0.5, 0.5, 0.5])]

    def getTrackedDeviceIndexForControllerRole(self, role):
        return {1: 1, 2: 2}[role]

    def pollNextEvent(self, event):
        if not self.events:
            return False
        kind, idx, age, button = self.events.pop(0)
        event.eventType, event.trackedDeviceIndex, event.eventAgeSeconds = kind, idx, age
        event.data = types.SimpleNamespace(controller=types.SimpleNamespace(button=button))
        return True

    def getDeviceToAbsoluteTrackingPose(self, universe, predict, n):
        assert predict == 0.0 and universe == self.mod.TrackingUniverseStanding
        return [types.SimpleNamespace(bDeviceIsConnected=self.connected[i], bPoseIsValid=self.valid[i],
                                      eTrackingResult=200, mDeviceToAbsoluteTracking=_matrix(self.poses[i]))
                for i in range(3)]


def fake_openvr():
    mod = types.SimpleNamespace(
        VRApplication_Other=4, k_unTrackedDeviceIndexInvalid=0xFFFFFFFF, k_unTrackedDeviceIndex_Hmd=0,
        TrackedControllerRole_LeftHand=1, TrackedControllerRole_RightHand=2, VREvent_Quit=700,
        VREvent_TrackedDeviceDeactivated=101, VREvent_ButtonPress=200, VREvent_ButtonUnpress=201,
        k_EButton_SteamVR_Trigger=33, TrackingUniverseStanding=1, k_unMaxTrackedDeviceCount=64,
        TrackingResult_Running_OK=200, VREvent_t=types.SimpleNamespace,
    )
    mod.system = FakeVRSystem(mod)
    mod.init = lambda kind: mod.system
    mod.shutdown = lambda: None
    return mod


def test_openvr_poses_buttons_timed_by_age_and_loss():
    mod = fake_openvr()
    now = {"t": 10.0}
    dev = OpenVRDevice(openvr_module=mod, clock=lambda: now["t"])
    dev.open()
    s = dev.read(0.0)
    np.testing.assert_allclose(np.abs(s.poses[:, 3:]), np.abs(np.stack(mod.system.poses)[:, 3:]), atol=1e-6)
    np.testing.assert_allclose(s.poses[:, :3], np.stack(mod.system.poses)[:, :3])
    assert not s.button
    mod.system.events = [(200, 1, 0.0, 33), (200, 2, 0.004, 33), (200, 2, 0.0, 2)]  # left trigger, right trigger, menu
    assert dev.read(0.011).button
    assert dev.edges == [(10.0 - 0.004, True)]
    # a press and its release between two ticks still shows once
    mod.system.events = [(201, 2, 0.006, 33), (200, 2, 0.004, 33), (201, 2, 0.001, 33)]
    assert dev.read(0.022).button
    assert not dev.read(0.033).button
    mod.system.valid[1] = False
    assert dev.read(0.044).tracked.tolist() == [True, False, True]
    mod.system.connected[2] = False
    with pytest.raises(DeviceLost, match="right controller disconnected"):
        dev.read(0.055)


def test_openvr_left_handed_uses_the_left_trigger_and_quit_is_loss():
    mod = fake_openvr()
    dev = OpenVRDevice(openvr_module=mod, handedness="left")
    dev.open()
    mod.system.events = [(200, 1, 0.0, 33)]
    assert dev.read(0.0).button
    mod.system.events = [(700, 0, 0.0, 0)]
    with pytest.raises(DeviceLost, match="quitting"):
        dev.read(0.01)


def test_openvr_without_steamvr_is_unavailable():
    mod = fake_openvr()

    def fail(kind):
        raise RuntimeError("VRInitError_Init_HmdNotFound")

    mod.init = fail
    with pytest.raises(DeviceUnavailable, match="HmdNotFound"):
        OpenVRDevice(openvr_module=mod).open()


def test_matrix_conversion_identity():
    np.testing.assert_allclose(matrix34_to_pose([[1, 0, 0, 1], [0, 1, 0, 2], [0, 0, 1, 3]]), [1, 2, 3, 0, 0, 0, 1])


# --- replay -----------------------------------------------------------------------------------
def test_replay_plays_a_recorded_stream_back_with_its_labels(tmp_path):
    src = generate_stream("orig", subject="s", height_m=1.7, handedness="right", reps=1, seed=4)
    with Dataset.create(tmp_path / "orig.h5", "gestures") as ds:
        ds.write_stream(src)
    dev = ReplayDevice(tmp_path / "orig.h5")
    dev.open()
    session = Session(config=SessionConfig(reps=3, countdown_s=0.0, gap_s=0.0, repeat_flagged=False))
    sink = MemorySink()
    Recorder(dev, session, sink, realtime=False).run()
    out = sink.to_stream("replayed")
    assert dev.finished
    n = src.n_frames
    assert n <= out.n_frames <= n + 9
    np.testing.assert_allclose(out.right[:n], src.right, atol=1e-6)
    # takes whose press was in the recording keep the recorded class
    keep = src.segments[(src.segments["flags"] & SegmentFlag.TOO_SHORT) == 0]
    got = {(int(s["start"]), int(s["label"])) for s in out.segments}
    assert {(int(s["start"]), int(s["label"])) for s in keep} <= got
    assert not (out.frame_flags & FrameFlag.DROPPED).any()


def test_replay_errors_name_the_file(tmp_path):
    bad = tmp_path / "nope.h5"
    bad.write_text("not hdf5")
    with pytest.raises(DeviceUnavailable, match=r"nope\.h5"):
        ReplayDevice(bad).open()
    with pytest.raises(DeviceUnavailable, match="needs a gestures file"):
        ReplayDevice()
