"""The serial protocol between the companion computer and the robot's microcontroller.

Binary frames, COBS-stuffed and ended by 0x00, with a version, a sequence number and a
CRC-16/CCITT-FALSE; byte layouts in `docs/serial-protocol.md`. Messages carry SI floats
here and fixed-point integers on the wire. Pure: no clock, no I/O.
"""

from __future__ import annotations

import binascii
import struct
from dataclasses import dataclass, field

from cobs import cobs

from virgort.errors import FrameError

# The messages live in `virgort.serial.messages` (issue 11); importable from here as before.
from virgort.serial.messages import MESSAGES as MESSAGES
from virgort.serial.messages import Boot as Boot
from virgort.serial.messages import Heartbeat as Heartbeat
from virgort.serial.messages import Imu as Imu
from virgort.serial.messages import Mag as Mag
from virgort.serial.messages import Message as Message
from virgort.serial.messages import MsgType as MsgType
from virgort.serial.messages import Odom as Odom
from virgort.serial.messages import ResetCause as ResetCause
from virgort.serial.messages import Status as Status
from virgort.serial.messages import StatusFlags as StatusFlags
from virgort.serial.messages import Wheels as Wheels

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
