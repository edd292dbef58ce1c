"""``udp``: poses streamed by a game engine (Unity, Unreal, an OpenXR app) over UDP or OSC.

Listens on loopback by default (``127.0.0.1:27015``). Each datagram carries one frame, in one
of two encodings (both documented in ``docs/collector.md``):

Binary (little-endian, 104 bytes)::

    offset  type      field
    0       4 bytes   magic  b"TCH1"
    4       uint32    seq    sequence number, +1 per frame (wraps at 2**32)
    8       float64   t      sender timestamp, seconds on the sender's monotonic clock
    16      uint8     bits   1 head tracked, 2 left tracked, 4 right tracked, 8 button held
    17      3 bytes   padding (zero)
    20      21 float32 head, left, right poses: x y z qx qy qz qw each (metres, +Y up, -Z forward)

OSC 1.0 message, address ``/touche/frame``, type tags ``,iid`` + 21 × ``f``: seq (int32),
bits (int32), t (float64), then the 21 pose floats (big-endian, as OSC requires).

Each read drains the socket without blocking and returns the newest frame: a packet whose
sequence number is older than one already seen is counted as reordered and ignored, a gap in
the numbers is counted as dropped, a repeat as a duplicate. No new packet since the last read
returns ``None`` (the recorder repeats the pose and flags the frame DROPPED); no packet for
``timeout_s`` after the stream started raises ``DeviceLost``. ``sender_offset`` estimates the
sender-to-local clock offset (the smallest arrival minus sender time seen).
"""

from __future__ import annotations

import socket
import struct
import time
from dataclasses import dataclass

import numpy as np

from collector.devices.base import DeviceLost, DeviceUnavailable, Sample

DESCRIPTION = "poses from a game engine over UDP/OSC (loopback by default)"
DEFAULT_PORT = 27015
MAGIC = b"TCH1"
_BIN = struct.Struct("<4sIdB3x21f")
OSC_ADDRESS = b"/touche/frame"
_OSC_TAGS = b",iid" + b"f" * 21
BIT_TRACKED = (1, 2, 4)
BIT_BUTTON = 8
SEQ_MOD = 2**32


def get_backend() -> type[UdpDevice]:
    return UdpDevice


def unavailable_reason() -> str:
    return ""


@dataclass(frozen=True)
class Frame:
    seq: int
    t: float
    poses: np.ndarray  # (3, 7)
    tracked: np.ndarray  # (3,)
    button: bool


class FormatError(ValueError):
    pass


def _bits(tracked, button) -> int:
    b = sum(bit for bit, ok in zip(BIT_TRACKED, tracked) if ok)
    return b | (BIT_BUTTON if button else 0)


def encode_frame(seq: int, t: float, poses, tracked=(True, True, True), button: bool = False) -> bytes:
    """One binary datagram."""
    p = np.asarray(poses, dtype=np.float32).reshape(21)
    return _BIN.pack(MAGIC, int(seq) % SEQ_MOD, float(t), _bits(tracked, button), *p.tolist())


def _osc_string(s: bytes) -> bytes:
    return s + b"\0" * (4 - len(s) % 4)


def encode_osc(seq: int, t: float, poses, tracked=(True, True, True), button: bool = False) -> bytes:
    """One OSC 1.0 message ``/touche/frame``."""
    p = np.asarray(poses, dtype=np.float32).reshape(21)
    seq32 = (int(seq) % SEQ_MOD) - (SEQ_MOD if int(seq) % SEQ_MOD >= 2**31 else 0)
    args = struct.pack(">iid21f", seq32, _bits(tracked, button), float(t), *p.tolist())
    return _osc_string(OSC_ADDRESS) + _osc_string(_OSC_TAGS) + args


def decode(data: bytes) -> Frame:
    """A datagram in either encoding; raises ``FormatError`` naming the problem."""
    if data[:4] == MAGIC:
        if len(data) != _BIN.size:
            raise FormatError(f"binary frame of {len(data)} bytes, expected {_BIN.size}")
        _, seq, t, bits, *p = _BIN.unpack(data)
    elif data[:1] == b"/":
        head = _osc_string(OSC_ADDRESS) + _osc_string(_OSC_TAGS)
        if not data.startswith(_osc_string(OSC_ADDRESS)):
            address = data.split(b"\0", 1)[0]
            raise FormatError(f"OSC address {address!r}, expected {OSC_ADDRESS!r}")
        if not data.startswith(head) or len(data) != len(head) + 4 + 4 + 8 + 84:
            raise FormatError("OSC /touche/frame must carry ,iid and 21 floats")
        seq, bits, t, *p = struct.unpack(">iid21f", data[len(head):])
        seq %= SEQ_MOD
    else:
        raise FormatError("not a Touché frame (neither TCH1 binary nor OSC)")
    poses = np.array(p, dtype=np.float64).reshape(3, 7)
    if not np.all(np.isfinite(poses)):
        raise FormatError("non-finite pose values")
    tracked = np.array([bool(bits & b) for b in BIT_TRACKED])
    return Frame(int(seq), float(t), poses, tracked, bool(bits & BIT_BUTTON))


@dataclass
class LinkStats:
    received: int = 0
    dropped: int = 0  # sequence numbers never seen (so far)
    reordered: int = 0  # arrived after a newer one: ignored
    duplicates: int = 0
    malformed: int = 0
    last_error: str = ""


class UdpDevice:
    name = "udp"

    def __init__(self, host: str = "127.0.0.1", port: int = DEFAULT_PORT, *, timeout_s: float = 1.0,
                 clock=time.monotonic, max_per_read: int = 10_000) -> None:
        self.host, self.port = host, int(port)
        self.timeout_s = float(timeout_s)
        self.clock = clock
        self.max_per_read = max_per_read
        self.stats = LinkStats()
        self.sender_offset: float | None = None
        self._sock: socket.socket | None = None
        self._latest: Frame | None = None
        self._fresh = False
        self._last_seq: int | None = None
        self._first_seq = 0
        self._missing: set[int] = set()
        self._last_arrival: float | None = None

    @property
    def address(self) -> tuple[str, int]:
        return self.host, self.port

    def open(self) -> None:
        if self._sock is not None:
            return
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            sock.bind((self.host, self.port))
        except OSError as e:
            sock.close()
            raise DeviceUnavailable(f"cannot listen on UDP {self.host}:{self.port}: {e.strerror or e}") from None
        sock.setblocking(False)
        self._sock = sock
        self.port = sock.getsockname()[1]  # port 0 picks a free one

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def poll(self) -> int:
        """Take every datagram waiting on the socket; returns how many arrived."""
        if self._sock is None:
            raise DeviceLost("the UDP socket is closed")
        n = 0
        while n < self.max_per_read:
            try:
                data = self._sock.recv(2048)
            except BlockingIOError:
                break
            except OSError as e:
                raise DeviceLost(f"UDP socket error: {e}") from None
            n += 1
            now = self.clock()
            self._last_arrival = now
            try:
                frame = decode(data)
            except FormatError as e:
                self.stats.malformed += 1
                self.stats.last_error = str(e)
                continue
            self._accept(frame, now)
        return n

    def _accept(self, frame: Frame, now: float) -> None:
        st = self.stats
        st.received += 1
        offset = now - frame.t
        self.sender_offset = offset if self.sender_offset is None else min(self.sender_offset, offset)
        if self._last_seq is None:
            self._last_seq = self._first_seq = frame.seq
        else:
            ahead = (frame.seq - self._last_seq) % SEQ_MOD
            if ahead == 0:
                st.duplicates += 1
                return
            if ahead >= SEQ_MOD // 2:  # older than the newest seen
                if frame.seq in self._missing:
                    self._missing.discard(frame.seq)
                    st.dropped -= 1
                    st.reordered += 1
                elif 0 < (self._first_seq - frame.seq) % SEQ_MOD < SEQ_MOD // 2:  # before the first seen
                    self._first_seq = frame.seq
                    st.reordered += 1
                else:
                    st.duplicates += 1
                return
            if ahead > 1:
                gap = [(self._last_seq + k) % SEQ_MOD for k in range(1, ahead)]
                st.dropped += len(gap)
                self._missing.update(gap[-1024:])
            self._last_seq = frame.seq
        self._latest = frame
        self._fresh = True

    def read(self, t: float) -> Sample | None:
        self.poll()
        now = self.clock()
        if self._last_arrival is not None and now - self._last_arrival > self.timeout_s:
            raise DeviceLost(f"no UDP packet on {self.host}:{self.port} for {now - self._last_arrival:.1f} s")
        if not self._fresh or self._latest is None:
            return None
        self._fresh = False
        f = self._latest
        return Sample(t=float(t), poses=f.poses, tracked=f.tracked, button=f.button)
