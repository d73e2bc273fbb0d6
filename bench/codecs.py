"""Codec cost per message: Zenoh payloads (`transport/codec.py`) and serial frames
(`serial/protocol.py`), beside their floors: json.dumps/loads of the same dict, and
struct.pack/unpack of the same frame payload.
"""

from __future__ import annotations

import json
import struct
import time
from typing import Any

from virgort.messages import MagSample, Pose, WheelCommand
from virgort.serial import protocol as sp
from virgort.transport import codec


def per_call_us(fn: Any, n: int, repeat: int = 5) -> float:
    """Best of `repeat` runs of `n` calls, µs per call."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, time.perf_counter() - t0)
    return best / n * 1e6


def run(quick: bool) -> dict[str, Any]:
    n = 2000 if quick else 20000
    mag = MagSample(12.345678, 123456, 3.1e-5, -1.2e-6, -4.0e-5, 0.123, 0.01)
    pose = Pose(12.345678, 123456, 0.4123, -0.0512, 0.1234, 0.03, 0.01)
    wheels = WheelCommand(12.345678, 123456, 0.031, 0.029, "track")
    out: dict[str, Any] = {"zenoh": {}, "serial": {}}
    for name, msg, enc, dec in (
        ("mag", mag, codec.encode_mag, codec.decode_mag),
        ("pose", pose, codec.encode_pose, codec.decode_pose),
        ("wheels", wheels, codec.encode_wheels, codec.decode_wheels),
    ):
        payload = enc(msg)
        d = json.loads(payload)
        out["zenoh"][name] = {
            "bytes": len(payload),
            "encode_us": per_call_us(lambda m=msg, e=enc: e(m), n),
            "decode_us": per_call_us(lambda p=payload, f=dec: f(p), n),
            "json_dumps_us": per_call_us(lambda d=d: json.dumps(d).encode(), n),
            "json_loads_us": per_call_us(lambda p=payload: json.loads(p), n),
        }
    frames = (
        ("wheels", sp.Wheels(0.031, 0.029)),
        ("mag", sp.Mag(12.345, 3.1e-5, -1.2e-6, -4.0e-5)),
        ("odom", sp.Odom(12.345, 0.41, -0.05, 0.12, 0.03, 0.01)),
    )
    for name, m in frames:
        wire = sp.encode_frame(m, 7)
        ints = m.LAYOUT.unpack(m.pack())
        layout = m.LAYOUT
        packed = layout.pack(*ints)
        dec = sp.FrameDecoder()
        out["serial"][name] = {
            "bytes": len(wire),
            "encode_us": per_call_us(lambda m=m: sp.encode_frame(m, 7), n),
            "decode_us": per_call_us(lambda w=wire, d=dec: d.feed(w), n),
            "struct_pack_us": per_call_us(lambda i=ints, s=layout: s.pack(*i), n),
            "struct_unpack_us": per_call_us(
                lambda b=packed, s=layout: s.unpack(b), n),
        }
    # The header + CRC alone, as a second floor for a whole frame.
    hdr = struct.Struct("<BBHB")
    out["serial"]["struct_header_pack_us"] = per_call_us(lambda: hdr.pack(1, 2, 3, 4), n)
    return out
