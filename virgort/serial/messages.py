"""The messages of the serial protocol: each names its type code, its struct and, per
field, the scale from SI to the wire's fixed-point integer (None: an integer on both
sides). Values saturate at the integer's range, as the hardware does. Byte layouts in
`docs/serial-protocol.md`; the framing around them is `virgort.serial.protocol`. Pure.
"""

from __future__ import annotations

import enum
import math
import struct
from dataclasses import dataclass, fields
from typing import ClassVar

from virgort.errors import FrameError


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
