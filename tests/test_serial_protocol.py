"""The serial frame codec: literal frames, round trips, error kinds, and a decoder fuzz."""

from __future__ import annotations

import math
import os
import re
import struct
from dataclasses import fields

import pytest
from cobs import cobs
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from virgort.errors import FrameError
from virgort.serial.protocol import (
    MAX_ENCODED,
    MESSAGES,
    Boot,
    Frame,
    FrameDecoder,
    FrameEncoder,
    Heartbeat,
    Imu,
    Mag,
    MsgType,
    Odom,
    Status,
    Wheels,
    crc16,
    decode_fragment,
    encode_frame,
    raw_frame,
)

FUZZ_CASES = 10_000 if os.environ.get("VIRGORT_FUZZ_LONG") == "1" else 1_000
# Examples each fuzz test's body really ran (read by test_fuzz_long_ran_with_many_cases).
FUZZ_RAN = {"random_bytes": 0, "damaged_frames": 0}


def test_crc_is_ccitt_false_check_value():
    """The CRC is CRC-16/CCITT-FALSE: its catalogue check value for "123456789"."""
    assert crc16(b"123456789") == 0x29B1


@pytest.mark.parametrize(
    ("msg", "seq", "wire"),
    [
        # Wheels 0.05 / -0.0123 m/s = 5000 / -1230 × 10 µm/s, seq 7 (docs/serial-protocol.md).
        (Wheels(0.05, -0.0123), 7, "04 01 01 07 08 04 88 13 32 fb 8b 5b 00"),
        (Heartbeat(1.234), 0, "03 01 02 01 04 04 d2 04 01 03 5a 6c 00"),
        (Boot(2, 0, 3), 65535, "07 01 03 ff ff 03 02 04 03 a0 65 00"),
    ],
)
def test_literal_frames(msg, seq, wire):
    """Known messages encode to the documented bytes and decode back."""
    expected = bytes.fromhex(wire)
    assert encode_frame(msg, seq) == expected
    assert FrameDecoder().feed(expected) == [Frame(seq, msg)]


def test_literal_frame_layout_by_hand():
    """A frame is COBS(version, type, seq LE, len, payload, CRC LE) + 0x00, built by hand."""
    payload = struct.pack("<Iiii", 1500, 30000, -2000, -40000)
    body = bytes([1, 0x10]) + struct.pack("<H", 258) + bytes([len(payload)]) + payload
    raw = body + struct.pack("<H", crc16(body))
    assert raw_frame(Mag(1.5, 30e-6, -2e-6, -40e-6), 258) == raw
    assert encode_frame(Mag(1.5, 30e-6, -2e-6, -40e-6), 258) == cobs.encode(raw) + b"\x00"


def _frame_with(body: bytes) -> bytes:
    """COBS fragment of `body` + its correct CRC (for crafting valid-CRC bad frames)."""
    return cobs.encode(body + struct.pack("<H", crc16(body)))


@pytest.mark.parametrize(
    ("fragment", "kind"),
    [
        (b"\x05\x01\x02", "framing"),  # COBS code runs past the end
        (b"\x01" * (MAX_ENCODED + 1), "framing"),
        (cobs.encode(b"\x01\x01\x00"), "length"),  # shorter than header + CRC
        (cobs.encode(raw_frame(Wheels(0.01, 0.02), 1)[:-1] + b"\x00"), "crc"),
        (_frame_with(bytes([2, 0x01, 1, 0, 4]) + bytes(4)), "version"),
        (_frame_with(bytes([1, 0x01, 1, 0, 5]) + bytes(4)), "length"),  # length field lies
        (_frame_with(bytes([1, 0x01, 1, 0, 3]) + bytes(3)), "length"),  # wrong size for type
        (_frame_with(bytes([1, 0x7F, 1, 0, 0])), "type"),
    ],
)
def test_decode_errors_have_their_kind(fragment, kind):
    """Each way a frame can be wrong raises FrameError of the matching kind."""
    with pytest.raises(FrameError) as info:
        decode_fragment(fragment)
    assert info.value.kind == kind


def test_decoder_counts_errors_and_sequence_gaps():
    """The decoder counts CRC and framing errors, and sequence gaps as lost frames."""
    enc = FrameEncoder()
    good = [enc.encode(Heartbeat(i)) for i in range(6)]
    bad_crc = bytearray(good[2])
    bad_crc[3] ^= 0x10
    stream = good[0] + good[1] + bytes(bad_crc) + b"\x07\x01\x00" + good[4] + good[5]
    dec = FrameDecoder()
    frames = dec.feed(stream)
    assert [f.seq for f in frames] == [0, 1, 4, 5]
    assert dec.stats.crc_errors == 1
    assert dec.stats.framing_errors == 1
    assert dec.stats.lost_frames == 2  # seq 2 (corrupt) and 3 (never sent)


def test_boot_restarts_sequence_without_counting_loss():
    """After a BOOT frame the sender's new sequence is not counted as lost frames."""
    a, b = FrameEncoder(500), FrameEncoder(0)
    dec = FrameDecoder()
    dec.feed(a.encode(Heartbeat(1)) + a.encode(Heartbeat(2)))
    dec.feed(b.encode(Boot(2, 0, 1)) + b.encode(Heartbeat(0)))
    assert dec.stats.frames == 4
    assert dec.stats.lost_frames == 0


def test_encoding_nan_is_refused():
    """A non-finite value is never put on the wire."""
    with pytest.raises(FrameError):
        encode_frame(Wheels(math.nan, 0.0), 0)


def test_out_of_range_saturates():
    """Values past a field's range saturate at full scale instead of wrapping around."""
    (frame,) = FrameDecoder().feed(encode_frame(Wheels(1e3, -1e3), 0))
    assert frame.msg.left == pytest.approx(32767e-5)
    assert frame.msg.right == pytest.approx(-32768e-5)


# ---------------------------------------------------------------------------
# Round trips


def _f(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


messages = st.one_of(
    st.builds(Wheels, _f(-0.3, 0.3), _f(-0.3, 0.3)),
    st.builds(Heartbeat, _f(0, 4e6)),
    st.builds(Boot, st.integers(0, 255), st.integers(0, 255), st.integers(0, 255)),
    st.builds(Mag, _f(0, 4e6), _f(-2e-3, 2e-3), _f(-2e-3, 2e-3), _f(-2e-3, 2e-3)),
    st.builds(Imu, _f(0, 4e6), _f(-4, 4), _f(-30, 30), _f(-30, 30), _f(-30, 30)),
    st.builds(Odom, _f(0, 4e6), _f(-100, 100), _f(-100, 100), _f(-4, 4), _f(-1, 1), _f(-9, 9)),
    st.builds(Status, _f(0, 4e6), st.integers(0, 65535), st.integers(0, 255),
              *[st.integers(0, 65535)] * 4,
              st.integers(0, 2**32 - 1), st.integers(0, 65535)),
)


@given(msg=messages, seq=st.integers(0, 65535))
def test_round_trip_within_one_quantum(msg, seq):
    """decode(encode(m)) equals m to within half a wire unit, field by field."""
    (frame,) = FrameDecoder().feed(encode_frame(msg, seq))
    assert frame.seq == seq and type(frame.msg) is type(msg)
    for name, scale in zip([f.name for f in fields(msg)], type(msg).SCALES, strict=True):
        got, want = getattr(frame.msg, name), getattr(msg, name)
        tol = 0 if scale is None else 0.5 / scale + 1e-12 * abs(want)
        assert abs(got - want) <= tol, name


@given(msg=messages, seq=st.integers(0, 65535))
def test_wire_bytes_are_a_fixed_point(msg, seq):
    """Re-encoding a decoded frame gives the same bytes: the wire form is canonical."""
    wire = encode_frame(msg, seq)
    (frame,) = FrameDecoder().feed(wire)
    assert encode_frame(frame.msg, frame.seq) == wire


@given(msgs=st.lists(messages, max_size=20), cuts=st.lists(st.integers(0, 2000), max_size=8))
def test_any_chunking_gives_the_same_frames(msgs, cuts):
    """Feeding a stream in arbitrary chunks yields exactly the frames that were sent."""
    enc = FrameEncoder()
    wires = [enc.encode(m) for m in msgs]
    stream = b"".join(wires)
    points = sorted({c % (len(stream) + 1) for c in cuts})
    chunks = [stream[a:b] for a, b in zip([0, *points], [*points, len(stream)], strict=True)]
    dec = FrameDecoder()
    got = [f for c in chunks for f in dec.feed(c)]
    assert [encode_frame(f.msg, f.seq) for f in got] == wires
    assert dec.stats.errors == 0 and dec.stats.lost_frames == 0


# ---------------------------------------------------------------------------
# Fuzz: no exception escapes, no invalid frame is accepted


def _is_valid_wire(frame: Frame, fragment: bytes) -> bool:
    return encode_frame(frame.msg, frame.seq) == fragment + b"\x00"


@settings(max_examples=FUZZ_CASES, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow], deadline=None)
@given(data=st.binary(max_size=300))
def test_fuzz_random_bytes(data):
    """Random bytes never raise, and every accepted frame is byte-for-byte valid."""
    FUZZ_RAN["random_bytes"] += 1
    dec = FrameDecoder()
    frames = dec.feed(data) + dec.feed(b"\x00")
    fragments = [f for f in data.split(b"\x00") if f]
    for fr in frames:
        assert any(_is_valid_wire(fr, frag) for frag in fragments)


@settings(max_examples=FUZZ_CASES, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow], deadline=None)
@given(msg=messages, seq=st.integers(0, 65535), data=st.data())
def test_fuzz_damaged_frames_are_never_accepted(msg, seq, data):
    """Bit flips, truncation and inserted bytes: a damaged frame is rejected and counted,
    and the next good frame still decodes."""
    FUZZ_RAN["damaged_frames"] += 1
    wire = bytearray(encode_frame(msg, seq))
    how = data.draw(st.sampled_from(["flip", "truncate", "insert"]))
    if how == "flip":
        i = data.draw(st.integers(0, len(wire) - 2))
        wire[i] ^= 1 << data.draw(st.integers(0, 7))
    elif how == "truncate":
        cut = data.draw(st.integers(1, len(wire) - 2))
        wire = wire[:cut] + b"\x00"
    else:
        i = data.draw(st.integers(0, len(wire) - 1))
        wire.insert(i, data.draw(st.integers(1, 255)))
    follow = encode_frame(Heartbeat(1.0), (seq + 1) % 65536)
    dec = FrameDecoder()
    frames = dec.feed(bytes(wire) + follow)
    assert frames == [Frame((seq + 1) % 65536, Heartbeat(1.0))]
    assert dec.stats.errors >= 1


@pytest.mark.fuzz_long
@pytest.mark.skipif(os.environ.get("VIRGORT_FUZZ_LONG") != "1", reason="VIRGORT_FUZZ_LONG=1")
def test_fuzz_long_ran_with_many_cases():
    """The opt-in long fuzz really ran ≥ 10,000 examples through each fuzz test's body
    (counted in the bodies; run the whole file, this test after the fuzz tests)."""
    assert FUZZ_RAN["random_bytes"] >= 10_000, FUZZ_RAN
    assert FUZZ_RAN["damaged_frames"] >= 10_000, FUZZ_RAN


_C_SIZES = {"uint8": 1, "int8": 1, "uint16": 2, "int16": 2, "uint32": 4, "int32": 4}


def test_every_type_has_a_documented_size():
    """Every message type's payload size, name and field layout matches the table in
    docs/serial-protocol.md (parsed from the doc: type, name, struct fields, bytes)."""
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "serial-protocol.md").read_text()
    rows = re.findall(r"^\| (0x[0-9a-f]{2}) \| (\w+) \| [^|]+ \| `([^`]*)`[^|]* \| (\d+) \|$",
                      doc, re.M)
    assert len(rows) >= 7, rows
    table = {int(t, 16): (name, layout, int(n)) for t, name, layout, n in rows}
    assert set(table) == set(MESSAGES)
    for mtype, (name, layout, size) in table.items():
        cls = MESSAGES[mtype]
        assert MsgType(mtype).name == name, (hex(mtype), name)
        assert cls.LAYOUT.size == size, (name, cls.LAYOUT.size, size)
        declared = [f.strip().split()[0] for f in layout.split(",")]
        assert sum(_C_SIZES[c] for c in declared) == size, (name, layout)


@given(st.binary(max_size=300))
def test_crc16_agrees_with_the_crc_package(data: bytes) -> None:
    """The stdlib CRC used on the wire is the catalogued CRC-16/CCITT-FALSE (IBM-3740)
    as computed by the independent `crc` package."""
    from crc import Calculator, Crc16

    assert crc16(data) == Calculator(Crc16.IBM_3740).checksum(data)
