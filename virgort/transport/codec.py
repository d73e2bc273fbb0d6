"""Payload encoding for every Zenoh key: compact UTF-8 JSON with the SI field names of
`virgort.messages`. Shared by the sim, the serial bridge, the runtime adapter and tools.

Every payload carries `t` (the publisher's monotonic clock, s) and `seq`. Decoders
validate types and finiteness and raise `DecodeError` (a `TransportError`) and nothing else.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

from virgort.errors import TransportError
from virgort.messages import MagSample, PlantStatus, Pose, WheelCommand

# Larger than any legitimate stream payload by far; refuses memory-eating garbage.
MAX_PAYLOAD_BYTES = 64 * 1024
MAX_REASON_CHARS = 64
MAX_FAULTS = 32
MAX_COUNTERS = 64


class DecodeError(TransportError):
    """A payload was not a valid encoding of the expected message; `field` names what."""

    def __init__(self, message: str, *, field: str | None = None):
        self.message = message
        self.field = field
        super().__init__(message)

    def __str__(self) -> str:
        return f"{self.field}: {self.message}" if self.field else self.message


def dumps(obj: Any) -> bytes:
    """Compact JSON, UTF-8. NaN and infinity are refused: they are not JSON."""
    try:
        return json.dumps(obj, separators=(",", ":"), ensure_ascii=False, allow_nan=False).encode()
    except (TypeError, ValueError) as exc:
        raise TransportError(f"cannot encode payload: {exc}") from exc


def jsonable(obj: Any) -> Any:
    """`obj` with non-finite floats as None and tuples as lists, so it is valid JSON."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if obj is None or isinstance(obj, (bool, int, str)):
        return obj
    return str(obj)



def _reject_constant(name: str) -> Any:
    raise ValueError(f"{name} is not allowed")


def loads(payload: bytes | bytearray | memoryview | str) -> Any:
    """Parse a JSON payload; NaN/Infinity literals, bad UTF-8 and oversize are DecodeErrors."""
    if isinstance(payload, str):
        text = payload
        if len(text) > MAX_PAYLOAD_BYTES:
            raise DecodeError(f"payload larger than {MAX_PAYLOAD_BYTES} bytes")
    else:
        raw = bytes(payload)
        if len(raw) > MAX_PAYLOAD_BYTES:
            raise DecodeError(f"payload larger than {MAX_PAYLOAD_BYTES} bytes")
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise DecodeError("payload is not UTF-8") from exc
    try:
        return json.loads(text, parse_constant=_reject_constant)
    except RecursionError as exc:
        raise DecodeError("payload nested too deeply") from exc
    except ValueError as exc:  # JSONDecodeError is a ValueError
        raise DecodeError(f"payload is not JSON: {exc}") from exc


def _obj(data: Any) -> Mapping[str, Any]:
    if not isinstance(data, dict):
        raise DecodeError(f"expected a JSON object, got {type(data).__name__}")
    return data


def _float(d: Mapping[str, Any], name: str, default: float | None = None) -> float:
    if name not in d:
        if default is None:
            raise DecodeError("missing", field=name)
        return default
    v = d[name]
    # bool is an int in Python; a true/false where a number belongs is a bug upstream.
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise DecodeError(f"expected a number, got {type(v).__name__}", field=name)
    f = float(v) if not isinstance(v, int) or abs(v) < 2**1023 else math.inf
    if not math.isfinite(f):
        raise DecodeError("not finite", field=name)
    return f


def _int(d: Mapping[str, Any], name: str) -> int:
    if name not in d:
        raise DecodeError("missing", field=name)
    v = d[name]
    if isinstance(v, bool) or not isinstance(v, int):
        raise DecodeError(f"expected an integer, got {type(v).__name__}", field=name)
    if not 0 <= v < 2**63:
        raise DecodeError("out of range [0, 2^63)", field=name)
    return v


def _bool(d: Mapping[str, Any], name: str, default: bool = False) -> bool:
    v = d.get(name, default)
    if not isinstance(v, bool):
        raise DecodeError(f"expected true/false, got {type(v).__name__}", field=name)
    return v


def _str(d: Mapping[str, Any], name: str, default: str = "", limit: int = MAX_REASON_CHARS) -> str:
    v = d.get(name, default)
    if not isinstance(v, str):
        raise DecodeError(f"expected a string, got {type(v).__name__}", field=name)
    if len(v) > limit:
        raise DecodeError(f"longer than {limit} characters", field=name)
    return v


def _head(d: Mapping[str, Any]) -> tuple[float, int]:
    return _float(d, "t"), _int(d, "seq")


# ---------------------------------------------------------------------------
# Messages


def encode_mag(m: MagSample) -> bytes:
    return dumps({"t": m.t, "seq": m.seq, "bx": m.bx, "by": m.by, "bz": m.bz,
                  "yaw": m.yaw, "yaw_rate": m.yaw_rate})


def decode_mag(payload: bytes | str) -> MagSample:
    d = _obj(loads(payload))
    t, seq = _head(d)
    return MagSample(t, seq, _float(d, "bx"), _float(d, "by"), _float(d, "bz"),
                     _float(d, "yaw"), _float(d, "yaw_rate", 0.0))


def encode_pose(p: Pose, ack: int | None = None) -> bytes:
    """`ack`: the seq of the newest wheel command the plant has received (see
    `virgort.transport.acks`); left out when there is none."""
    d: dict[str, Any] = {"t": p.t, "seq": p.seq, "x": p.x, "y": p.y, "yaw": p.yaw,
                         "v": p.v, "omega": p.omega}
    if ack is not None:
        d["ack"] = ack
    return dumps(d)


def decode_pose(payload: bytes | str) -> Pose:
    return decode_pose_ack(payload)[0]


def decode_pose_ack(payload: bytes | str) -> tuple[Pose, int | None]:
    """A pose and the wheel command seq it acknowledges (None: it carries none)."""
    d = _obj(loads(payload))
    t, seq = _head(d)
    pose = Pose(t, seq, _float(d, "x"), _float(d, "y"), _float(d, "yaw"),
                _float(d, "v", 0.0), _float(d, "omega", 0.0))
    return pose, (_int(d, "ack") if "ack" in d else None)


def encode_wheels(c: WheelCommand) -> bytes:
    return dumps({"t": c.t, "seq": c.seq, "left": c.left, "right": c.right,
                  "reason": c.reason})


def decode_wheels(payload: bytes | str) -> WheelCommand:
    d = _obj(loads(payload))
    t, seq = _head(d)
    return WheelCommand(t, seq, _float(d, "left"), _float(d, "right"), _str(d, "reason"))


def encode_plant_status(s: PlantStatus) -> bytes:
    return dumps({"t": s.t, "seq": s.seq, "tumbled": s.tumbled, "contact": s.contact,
                  "watchdog_stopped": s.watchdog_stopped, "faults": list(s.faults),
                  "counters": dict(s.counters)})


def decode_plant_status(payload: bytes | str) -> PlantStatus:
    d = _obj(loads(payload))
    t, seq = _head(d)
    faults = d.get("faults", [])
    if not isinstance(faults, list) or len(faults) > MAX_FAULTS:
        raise DecodeError(f"expected a list of at most {MAX_FAULTS} strings", field="faults")
    for i, f in enumerate(faults):
        if not isinstance(f, str) or len(f) > MAX_REASON_CHARS:
            raise DecodeError("expected a short string", field=f"faults[{i}]")
    counters = d.get("counters", {})
    if not isinstance(counters, dict) or len(counters) > MAX_COUNTERS:
        raise DecodeError(f"expected an object of at most {MAX_COUNTERS} integers",
                          field="counters")
    for k in counters:
        _int(counters, k)
    return PlantStatus(t, seq, _bool(d, "tumbled"), _bool(d, "contact"),
                       _bool(d, "watchdog_stopped"), tuple(faults), dict(counters))


# ---------------------------------------------------------------------------
# Runtime status and events: open-ended JSON objects with a fixed head


def encode_record(t: float, seq: int, body: Mapping[str, Any]) -> bytes:
    """A status or event record: `body`'s fields plus `t` and `seq` (which win)."""
    return dumps({**body, "t": t, "seq": seq})


def decode_record(payload: bytes | str, *, require: tuple[str, ...] = ()) -> dict[str, Any]:
    """A status/event record as a dict, with `t` and `seq` checked and `require`d keys present."""
    d = _obj(loads(payload))
    _head(d)
    for name in require:
        if name not in d:
            raise DecodeError("missing", field=name)
    return dict(d)


def encode_event(t: float, seq: int, kind: str, body: Mapping[str, Any] | None = None) -> bytes:
    """An event on runtime/events: `kind` names it (e.g. "avoid", "safe_stop", "estop")."""
    return encode_record(t, seq, {**(body or {}), "kind": kind})


def decode_event(payload: bytes | str) -> dict[str, Any]:
    d = decode_record(payload, require=("kind",))
    _str(d, "kind")
    return d
