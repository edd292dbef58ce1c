"""``openvr``: SteamVR through the ``openvr`` package (optional extra ``touche-studio[openvr]``).

Reads the HMD and both controllers (by controller role) at zero prediction in the standing
universe, each tick. The gesture button is the trigger of the upper hand's controller (the
right one, the left for a left-handed player); its edges come from the event queue and are
timed by the event's age (``now - eventAgeSeconds``), and a press released before the next tick
still shows for one frame. A controller or HMD that disconnects, or SteamVR quitting, raises
``DeviceLost``; the recorder then tries to reopen it.

The SDK is imported only when the backend is asked for: without it the backend is unavailable
with the reason. Tests pass a fake module (``openvr_module=``).
"""

from __future__ import annotations

import time

import numpy as np
from scipy.spatial.transform import Rotation

from collector.devices.base import DeviceLost, DeviceUnavailable, Sample

DESCRIPTION = "SteamVR headset and controllers (openvr package)"
_STATE = {"reason": ""}  # why the SDK is unavailable, set when it is looked up


def _sdk():
    try:
        import openvr
    except ImportError:
        _STATE["reason"] = "the openvr package is not installed (pip install 'touche-studio[openvr]')"
        return None
    except OSError as e:  # the package is there but libopenvr_api cannot load
        _STATE["reason"] = f"the openvr package cannot load its library ({e})"
        return None
    return openvr


def get_backend() -> type[OpenVRDevice] | None:
    return OpenVRDevice if _sdk() is not None else None


def unavailable_reason() -> str:
    _sdk()
    return _STATE["reason"]


def matrix34_to_pose(m) -> np.ndarray:
    """(7,) pose of an OpenVR HmdMatrix34_t (row-major 3×4, metres, +Y up, -Z forward)."""
    a = np.array([[m[i][j] for j in range(4)] for i in range(3)], dtype=np.float64)
    q = Rotation.from_matrix(a[:, :3]).as_quat()
    return np.concatenate([a[:, 3], q])


class OpenVRDevice:
    name = "openvr"

    def __init__(self, *, handedness: str = "right", openvr_module=None, clock=time.monotonic) -> None:
        self.handedness = handedness
        self._vr_mod = openvr_module
        self.clock = clock
        self._system = None
        self._pressed = False
        self.edges: list[tuple[float, bool]] = []  # (time on our clock, pressed) of every button edge

    def _mod(self):
        mod = self._vr_mod or _sdk()
        if mod is None:
            raise DeviceUnavailable(_STATE["reason"])
        return mod

    def open(self) -> None:
        vr = self._mod()
        if self._system is None:
            try:
                self._system = vr.init(vr.VRApplication_Other)
            except Exception as e:
                raise DeviceUnavailable(f"SteamVR is not running or sees no headset ({e})") from None
        for role, what in self._roles(vr):
            idx = self._index(vr, role)
            if idx == vr.k_unTrackedDeviceIndexInvalid:
                raise DeviceUnavailable(f"SteamVR sees no {what}")

    def close(self) -> None:
        if self._system is not None:
            try:
                self._mod().shutdown()
            finally:
                self._system = None

    def _roles(self, vr):
        return ((None, "headset"), (vr.TrackedControllerRole_LeftHand, "left controller"),
                (vr.TrackedControllerRole_RightHand, "right controller"))

    def _index(self, vr, role) -> int:
        if role is None:
            return vr.k_unTrackedDeviceIndex_Hmd
        return self._system.getTrackedDeviceIndexForControllerRole(role)

    def _poll_events(self, vr, upper_index: int) -> bool:
        """Apply queued events; True when a press happened since the last read."""
        event = vr.VREvent_t()
        now = self.clock()
        pressed_since = False
        while self._system.pollNextEvent(event):
            kind = event.eventType
            if kind == vr.VREvent_Quit:
                raise DeviceLost("SteamVR is quitting")
            if kind == vr.VREvent_TrackedDeviceDeactivated:
                raise DeviceLost(f"SteamVR device {event.trackedDeviceIndex} was deactivated")
            if event.trackedDeviceIndex != upper_index:
                continue
            if kind in (vr.VREvent_ButtonPress, vr.VREvent_ButtonUnpress) and \
                    event.data.controller.button == vr.k_EButton_SteamVR_Trigger:
                pressed = kind == vr.VREvent_ButtonPress
                self.edges.append((now - float(event.eventAgeSeconds), pressed))
                self._pressed = pressed
                pressed_since |= pressed
        return pressed_since

    def read(self, t: float) -> Sample:
        vr = self._mod()
        if self._system is None:
            raise DeviceLost("SteamVR is not open")
        roles = self._roles(vr)
        indices = [self._index(vr, role) for role, _ in roles]
        upper = indices[2] if self.handedness == "right" else indices[1]
        pressed_since = self._poll_events(vr, upper)
        poses_raw = self._system.getDeviceToAbsoluteTrackingPose(vr.TrackingUniverseStanding, 0.0,
                                                                 vr.k_unMaxTrackedDeviceCount)
        poses = np.zeros((3, 7))
        tracked = np.zeros(3, dtype=bool)
        for j, ((_, what), idx) in enumerate(zip(roles, indices)):
            if idx == vr.k_unTrackedDeviceIndexInvalid:
                raise DeviceLost(f"SteamVR lost the {what}")
            p = poses_raw[idx]
            if not p.bDeviceIsConnected:
                raise DeviceLost(f"the {what} disconnected")
            poses[j] = matrix34_to_pose(p.mDeviceToAbsoluteTracking)
            tracked[j] = bool(p.bPoseIsValid) and p.eTrackingResult == vr.TrackingResult_Running_OK
        poses[~tracked] = (0, 0, 0, 0, 0, 0, 1)  # the recorder repeats the last tracked pose
        # a press released before this tick still shows once, so no take is lost
        return Sample(t=float(t), poses=poses, tracked=tracked, button=self._pressed or pressed_since)
