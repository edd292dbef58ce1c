"""The UDP/OSC backend against its sender script, on loopback only (bounded loops)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from collector.devices import DeviceLost, DeviceUnavailable
from collector.devices.udp import FormatError, UdpDevice, decode, encode_frame, encode_osc
from collector.devices.udp_sender import plan
from collector.recorder import MemorySink, Recorder
from collector.session import Session, SessionConfig
from touche.data import FrameFlag

ROOT = Path(__file__).resolve().parents[2]
POSES = np.array([[0.1, 1.6, 0.2, 0, 0, 0, 1], [-0.2, 1.1, -0.3, 0, 0.7071068, 0, 0.7071068],
                  [0.2, 1.2, -0.3, 0.5, 0.5, 0.5, 0.5]])


@pytest.mark.parametrize("encode", [encode_frame, encode_osc], ids=["binary", "osc"])
def test_round_trip(encode):
    f = decode(encode(4_000_000_000, 12.5, POSES, (True, False, True), True))
    assert f.seq == 4_000_000_000 and f.t == 12.5 and f.button
    assert f.tracked.tolist() == [True, False, True]
    np.testing.assert_allclose(f.poses, POSES, atol=1e-6)


def test_malformed_datagrams_are_rejected_with_the_reason():
    with pytest.raises(FormatError, match="104"):
        decode(encode_frame(1, 0.0, POSES)[:-4])
    with pytest.raises(FormatError, match="neither"):
        decode(b"hello")
    with pytest.raises(FormatError, match="address"):
        decode(b"/other\0\0,i\0\0\0\0\0\1")


def _drain(dev, until, timeout=5.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        dev.poll()
        if until():
            return
        time.sleep(0.005)


def _sender(port, *args):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "collector.devices.udp_sender", "--port", str(port), *args],
                          capture_output=True, text=True, timeout=60, env=env, cwd=ROOT, check=True)


@pytest.mark.parametrize("osc", [False, True], ids=["binary", "osc"])
def test_sender_script_with_drops_and_reordering(osc):
    dev = UdpDevice(port=0)
    dev.open()
    try:
        args = ["--frames", "400", "--rate", "2000", "--drop", "0.08", "--reorder", "0.08", "--seed", "3", "--report"]
        done = _sender(dev.port, *args, *(["--osc"] if osc else []))
        report = json.loads(done.stdout.strip().splitlines()[-1])
        _drain(dev, lambda: dev.stats.received >= report["sent"])
        st = dev.stats
        assert st.received == report["sent"] and st.malformed == 0
        last = max(set(range(400)) - set(report["dropped"]))
        assert st.dropped == sum(1 for d in report["dropped"] if d < last)
        assert st.reordered == len(report["reordered"]) > 5
        assert st.duplicates == 0
        assert dev._latest.seq == last
        assert dev.sender_offset is not None and abs(dev.sender_offset) < 5.0
    finally:
        dev.close()


def test_plan_is_what_the_report_says():
    order, dropped, reordered = plan(100, 0.1, 0.1, seed=0)
    assert sorted(order) == sorted(set(range(100)) - set(dropped))
    assert all(order.index(r) == order.index(r + 0) and order.index(r) > 0 for r in reordered)


def test_recorder_over_udp_flags_gaps_and_loss():
    dev = UdpDevice(port=0, timeout_s=0.3)
    dev.open()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "collector.devices.udp_sender", "--port", str(dev.port),
                             "--seconds", "1.2", "--rate", "90", "--drop", "0.1", "--seed", "5"], env=env, cwd=ROOT)
    try:
        _drain(dev, lambda: dev.stats.received > 0, timeout=20)
        sink = MemorySink()
        rec = Recorder(dev, Session(config=SessionConfig(reps=1)), sink, reconnect_s=0.2)
        rec.run(max_seconds=2.0)
    finally:
        proc.wait(timeout=20)
        dev.close()
    s = sink.to_stream("udp")
    flags = s.frame_flags
    assert s.n_frames == 180
    received = flags == 0
    assert received.sum() > 50  # frames that came in
    assert (flags == FrameFlag.DROPPED).sum() >= 5  # the sender's gaps
    assert (flags & FrameFlag.DEVICE_LOST).sum() > 30  # the sender stopped: lost after 0.3 s
    assert np.all(np.isfinite(s.right))


def test_port_in_use_is_unavailable_with_the_reason():
    a = UdpDevice(port=0)
    a.open()
    try:
        b = UdpDevice(port=a.port)
        with pytest.raises(DeviceUnavailable, match=f"127.0.0.1:{a.port}"):
            b.open()
    finally:
        a.close()


def test_silence_after_the_stream_started_is_a_lost_device():
    now = {"t": 0.0}
    dev = UdpDevice(port=0, timeout_s=0.5, clock=lambda: now["t"])
    dev.open()
    try:
        import socket

        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.sendto(encode_frame(0, 0.0, POSES), ("127.0.0.1", dev.port))
        s.close()
        _drain(dev, lambda: dev.stats.received == 1)
        assert dev.read(0.0).poses[0, 1] == pytest.approx(1.6)
        assert dev.read(0.01) is None  # nothing new since
        now["t"] = 1.0
        with pytest.raises(DeviceLost, match="no UDP packet"):
            dev.read(1.0)
    finally:
        dev.close()
