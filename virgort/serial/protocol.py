"""The serial protocol between the companion computer and the robot's microcontroller.

Binary frames, COBS-stuffed and ended by 0x00, with a version, a sequence number and a
CRC-16/CCITT-FALSE; byte layouts in `docs/serial-protocol.md`. Messages carry SI floats
here and fixed-point integers on the wire. Pure: no clock, no I/O.
"""

from __future__ import annotations

import binascii
import enum
import math
import struct
from dataclasses import dataclass, field, fields
from typing import ClassVar

from cobs import cobs

from virgort.errors import FrameError

VERSION = 1
HEADER = struct.Struct("<BBHB")  # version, type, seq, payload length
CRC = struct.Struct("<H")
MAX_PAYLOAD = 64
MIN_RAW = HEADER.size + CRC.size
MAX_RAW = HEADER.size + MAX_PAYLOAD + CRC.size
# COBS adds one byte per 254 started; a fragment longer than this cannot be a frame.
MAX_ENCODED = MAX_RAW + (MAX_RAW + 253) // 254
SEQ_MOD = 1 << 16
# A jump of the sequence number larger than this is a restart of the sender, not loss.
MAX_SEQ_GAP = 1024

# CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, xorout 0; "123456789"
# → 0x29B1. It is the CRC the STM32 CRC unit and most C snippets compute without options.
# The standard library's `binascii.crc_hqx` is exactly this CRC, in C: 0.14 µs for a
# 25-byte frame where the pure-Python `crc` package took 25 µs (the tests check the two
# agree).


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of `data`."""
    return binascii.crc_hqx(data, 0xFFFF)


class MsgType(enum.IntEnum):
    WHEELS = 0x01
    HEARTBEAT = 0x02
    BOOT = 0x03
    MAG = 0x10
    IMU = 0x11
    ODOM = 0x12
    STATUS = 0x20


class StatusFlags(enum.IntFlag):
    NONE = 0
    WATCHDOG_STOPPED = 1 << 0
    TUMBLED = 1 << 1
    CONTACT = 1 << 2
    IMU_FAULT = 1 << 3
    MAG_FAULT = 1 << 4
    MOTOR_FAULT = 1 << 5
    LOW_BATTERY = 1 << 6
    TX_OVERFLOW = 1 << 7


class ResetCause(enum.IntEnum):
    """Why the microcontroller last started (from the STM32's RCC_CSR flags)."""

    POWER_ON = 0
    PIN = 1
    SOFTWARE = 2
    IWDG = 3  # the hardware watchdog: the firmware hung
    BROWN_OUT = 4
    UNKNOWN = 255


# ---------------------------------------------------------------------------
# Messages. Each names its struct and, per field, the scale from SI to wire integer
# (None: the field is already an integer on both sides).


def _to_int(value: float | int, scale: float | None, fmt: str) -> int:
    if scale is None:
        out = int(value)
    else:
        x = float(value) * scale
        if not math.isfinite(x):
            raise FrameError(f"non-finite value {value!r} cannot be sent", kind="range")
        out = round(x)
    lo, hi = _RANGES[fmt]
    # Saturate: a sensor past its range reads full scale, as the hardware does.
    return lo if out < lo else hi if out > hi else out


_RANGES = {
    "b": (-(1 << 7), (1 << 7) - 1),
    "B": (0, (1 << 8) - 1),
    "h": (-(1 << 15), (1 << 15) - 1),
    "H": (0, (1 << 16) - 1),
    "i": (-(1 << 31), (1 << 31) - 1),
    "I": (0, (1 << 32) - 1),
}


class Message:
    """Base of the message types; subclasses are frozen dataclasses."""

    __slots__ = ()
    TYPE: ClassVar[MsgType]
    LAYOUT: ClassVar[struct.Struct]
    SCALES: ClassVar[tuple[float | None, ...]]

    def pack(self) -> bytes:
        fmts = self.LAYOUT.format.lstrip("<")
        names = [f.name for f in fields(self)]  # type: ignore[arg-type]
        ints = [
            _to_int(getattr(self, n), s, f)
            for n, s, f in zip(names, self.SCALES, fmts, strict=True)
        ]
        return self.LAYOUT.pack(*ints)

    @classmethod
    def unpack(cls, payload: bytes) -> Message:
        if len(payload) != cls.LAYOUT.size:
            raise FrameError(
                f"{cls.TYPE.name} payload is {len(payload)} bytes, expected {cls.LAYOUT.size}",
                kind="length",
            )
        ints = cls.LAYOUT.unpack(payload)
        values = [i if s is None else i / s for i, s in zip(ints, cls.SCALES, strict=True)]
        return cls(*values)


@dataclass(frozen=True, slots=True)
class Wheels(Message):
    """Host → robot: target wheel surface speeds, m/s. Feeds the firmware watchdog."""

    TYPE: ClassVar[MsgType] = MsgType.WHEELS
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<hh")
    SCALES: ClassVar[tuple[float | None, ...]] = (1e5, 1e5)  # units of 10 µm/s
    left: float
    right: float


@dataclass(frozen=True, slots=True)
class Heartbeat(Message):
    """Both ways: the sender is alive; its uptime, s (ms on the wire)."""

    TYPE: ClassVar[MsgType] = MsgType.HEARTBEAT
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<I")
    SCALES: ClassVar[tuple[float | None, ...]] = (1e3,)
    uptime: float


@dataclass(frozen=True, slots=True)
class Boot(Message):
    """Robot → host, first frame after a start: why it started, firmware version."""

    TYPE: ClassVar[MsgType] = MsgType.BOOT
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<BBB")
    SCALES: ClassVar[tuple[float | None, ...]] = (None, None, None)
    reset_cause: int
    fw_major: int
    fw_minor: int


@dataclass(frozen=True, slots=True)
class Mag(Message):
    """Robot → host: magnetometer, body frame (x fwd, y left, z up), T (nT on the wire)."""

    TYPE: ClassVar[MsgType] = MsgType.MAG
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<Iiii")
    SCALES: ClassVar[tuple[float | None, ...]] = (1e3, 1e9, 1e9, 1e9)
    t: float  # robot uptime at the sample, s
    bx: float
    by: float
    bz: float


@dataclass(frozen=True, slots=True)
class Imu(Message):
    """Robot → host: IMU heading (world, CCW from +x), rad, and body rates, rad/s."""

    TYPE: ClassVar[MsgType] = MsgType.IMU
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<Iiiii")
    SCALES: ClassVar[tuple[float | None, ...]] = (1e3, 1e6, 1e6, 1e6, 1e6)
    t: float
    yaw: float
    wx: float
    wy: float
    wz: float


@dataclass(frozen=True, slots=True)
class Odom(Message):
    """Robot → host: pose integrated from the wheels since the last start (m, rad), and
    forward speed (m/s) and yaw rate (rad/s). Restarts at zero after every reset."""

    TYPE: ClassVar[MsgType] = MsgType.ODOM
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<Iiiiii")
    SCALES: ClassVar[tuple[float | None, ...]] = (1e3, 1e6, 1e6, 1e6, 1e6, 1e6)
    t: float
    x: float
    y: float
    yaw: float
    v: float
    omega: float


@dataclass(frozen=True, slots=True)
class Status(Message):
    """Robot → host: flags, last reset cause, and the firmware's receive counters."""

    TYPE: ClassVar[MsgType] = MsgType.STATUS
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<IHBHHHHIH")
    SCALES: ClassVar[tuple[float | None, ...]] = (1e3, *([None] * 8))
    t: float
    flags: int
    reset_cause: int
    watchdog_trips: int
    crc_errors: int
    framing_errors: int
    lost_frames: int
    frames_rx: int
    tx_dropped: int

    def has(self, flag: StatusFlags) -> bool:
        return bool(self.flags & flag)


MESSAGES: dict[int, type[Message]] = {
    cls.TYPE: cls for cls in (Wheels, Heartbeat, Boot, Mag, Imu, Odom, Status)
}
assert all(c.LAYOUT.size <= MAX_PAYLOAD for c in MESSAGES.values())


# ---------------------------------------------------------------------------
# Frames


@dataclass(frozen=True, slots=True)
class Frame:
    seq: int
    msg: Message


def raw_frame(msg: Message, seq: int) -> bytes:
    """Header + payload + CRC, before COBS."""
    payload = msg.pack()
    head = HEADER.pack(VERSION, msg.TYPE, seq % SEQ_MOD, len(payload))
    body = head + payload
    return body + CRC.pack(crc16(body))


def encode_frame(msg: Message, seq: int) -> bytes:
    """The bytes on the wire: COBS(header + payload + CRC) followed by 0x00."""
    wire: bytes = cobs.encode(raw_frame(msg, seq)) + b"\x00"  # cobs has no type hints
    return wire


def parse_raw(raw: bytes) -> Frame:
    """Check and decode one unstuffed frame. Raises FrameError only."""
    if len(raw) < MIN_RAW or len(raw) > MAX_RAW:
        raise FrameError(f"frame of {len(raw)} bytes", kind="length")
    body, (crc,) = raw[:-2], CRC.unpack(raw[-2:])
    if crc16(body) != crc:
        raise FrameError("CRC mismatch", kind="crc")
    version, mtype, seq, length = HEADER.unpack(body[: HEADER.size])
    if version != VERSION:
        raise FrameError(f"protocol version {version}, expected {VERSION}", kind="version")
    if length != len(body) - HEADER.size:
        raise FrameError(
            f"length field {length}, payload {len(body) - HEADER.size}", kind="length"
        )
    cls = MESSAGES.get(mtype)
    if cls is None:
        raise FrameError(f"unknown message type 0x{mtype:02x}", kind="type")
    return Frame(seq, cls.unpack(body[HEADER.size :]))


def decode_fragment(fragment: bytes) -> Frame:
    """One fragment between delimiters (without the 0x00). Raises FrameError only."""
    if len(fragment) > MAX_ENCODED:
        raise FrameError(f"fragment of {len(fragment)} bytes", kind="framing")
    try:
        raw = cobs.decode(fragment)
    except cobs.DecodeError as exc:
        raise FrameError(f"bad COBS: {exc}", kind="framing") from exc
    return parse_raw(raw)


class FrameEncoder:
    """Numbers outgoing frames: one sequence per sender, wrapping at 2^16."""

    def __init__(self, first_seq: int = 0) -> None:
        self.seq = first_seq % SEQ_MOD
        self.frames = 0

    def encode(self, msg: Message) -> bytes:
        out = encode_frame(msg, self.seq)
        self.seq = (self.seq + 1) % SEQ_MOD
        self.frames += 1
        return out


@dataclass
class DecoderStats:
    frames: int = 0
    bytes: int = 0
    crc_errors: int = 0
    framing_errors: int = 0
    version_errors: int = 0
    length_errors: int = 0
    type_errors: int = 0
    lost_frames: int = 0
    seq_restarts: int = 0
    last_error: str = ""
    by_kind: dict[str, int] = field(default_factory=dict)

    @property
    def errors(self) -> int:
        return (
            self.crc_errors
            + self.framing_errors
            + self.version_errors
            + self.length_errors
            + self.type_errors
        )


class FrameDecoder:
    """Incremental decoder: feed any bytes, get the valid frames back. Never raises;
    every rejected fragment is counted by kind, every sequence gap as lost frames."""

    def __init__(self) -> None:
        self.stats = DecoderStats()
        self._buf = bytearray()
        self._overflow = False
        self._skip_first = False
        self._last_seq: int | None = None

    def resync(self) -> None:
        """After (re)opening a port: a bad first fragment is the tail of a frame we
        joined halfway, so drop it without counting; forget the sender's sequence."""
        self._buf.clear()
        self._overflow = False
        self._skip_first = True
        self._last_seq = None

    def restart_sequence(self) -> None:
        """The sender restarted (BOOT): its next sequence number is not a gap."""
        self._last_seq = None

    def feed(self, data: bytes) -> list[Frame]:
        self.stats.bytes += len(data)
        out: list[Frame] = []
        start = 0
        while True:
            end = data.find(b"\x00", start)
            if end < 0:
                self._append(data[start:])
                return out
            self._append(data[start:end])
            fragment, overflow = bytes(self._buf), self._overflow
            self._buf.clear()
            self._overflow = False
            start = end + 1
            if not fragment and not overflow:
                continue  # back-to-back delimiters are idle fill, not errors
            quiet, self._skip_first = self._skip_first, False
            frame = self._check(fragment, overflow, quiet=quiet)
            if frame is not None:
                out.append(frame)

    def _append(self, chunk: bytes) -> None:
        if self._overflow:
            return
        if len(self._buf) + len(chunk) > MAX_ENCODED:
            # Garbage without delimiters must not grow memory: keep the fact, not the bytes.
            self._overflow = True
            self._buf.clear()
            return
        self._buf += chunk

    def _check(self, fragment: bytes, overflow: bool, *, quiet: bool) -> Frame | None:
        try:
            if overflow:
                raise FrameError("no delimiter within the longest frame", kind="framing")
            frame = decode_fragment(fragment)
        except FrameError as exc:
            if not quiet:  # the tail of a frame we joined halfway is not an error
                self._count(exc)
            return None
        self._track(frame)
        self.stats.frames += 1
        return frame

    def _count(self, exc: FrameError) -> None:
        s = self.stats
        name = f"{exc.kind}_errors"
        if hasattr(s, name):
            setattr(s, name, getattr(s, name) + 1)
        s.by_kind[exc.kind] = s.by_kind.get(exc.kind, 0) + 1
        s.last_error = str(exc)

    def _track(self, frame: Frame) -> None:
        if frame.msg.TYPE == MsgType.BOOT:
            self._last_seq = None
        if self._last_seq is not None:
            gap = (frame.seq - self._last_seq - 1) % SEQ_MOD
            if gap <= MAX_SEQ_GAP:
                self.stats.lost_frames += gap
            else:
                self.stats.seq_restarts += 1
        self._last_seq = frame.seq
