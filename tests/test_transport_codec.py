"""Key layout and payload codecs: round trips, table cases and decoder fuzzing."""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from virgort.errors import TransportError
from virgort.messages import MagSample, PlantStatus, Pose, WheelCommand
from virgort.transport import codec, keys

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
seqs = st.integers(min_value=0, max_value=2**63 - 1)

mags = st.builds(MagSample, finite, seqs, finite, finite, finite, finite, finite)
poses = st.builds(Pose, finite, seqs, finite, finite, finite, finite, finite)
wheels = st.builds(WheelCommand, finite, seqs, finite, finite,
                   st.text(max_size=codec.MAX_REASON_CHARS))
statuses = st.builds(
    PlantStatus, finite, seqs, st.booleans(), st.booleans(), st.booleans(),
    st.lists(st.text(max_size=20), max_size=5).map(tuple),
    st.dictionaries(st.text(max_size=10), st.integers(0, 2**62), max_size=5),
)

CODECS = [
    (mags, codec.encode_mag, codec.decode_mag),
    (poses, codec.encode_pose, codec.decode_pose),
    (wheels, codec.encode_wheels, codec.decode_wheels),
    (statuses, codec.encode_plant_status, codec.decode_plant_status),
]
DECODERS = [codec.decode_mag, codec.decode_pose, codec.decode_wheels,
            codec.decode_plant_status, codec.decode_event, codec.decode_record]


def test_key_layout():
    """Every key sits under virgo/<robot>/ with the documented relative path."""
    k = keys.RobotKeys("r1")
    assert k.mag == "virgo/r1/sensor/mag"
    assert k.pose == "virgo/r1/state/pose"
    assert k.plant_status == "virgo/r1/plant/status"
    assert k.wheels == "virgo/r1/drive/wheels"
    assert k.runtime_status == "virgo/r1/runtime/status"
    assert k.events == "virgo/r1/runtime/events"
    assert k.cmd("goto") == "virgo/r1/cmd/goto"
    assert k.alive_runtime == "virgo/r1/alive/runtime/**"
    assert k.runtime_token("z1") == "virgo/r1/alive/runtime/z1"
    assert k.alive_plant == "virgo/r1/alive/plant/**"
    assert k.plant_token("z1") == "virgo/r1/alive/plant/z1"
    assert keys.verb_of(k.cmd("estop")) == "estop"
    assert keys.verb_of(k.mag) is None
    assert keys.robot_of(k.pose) == "r1"


@pytest.mark.parametrize("bad", ["", "a/b", "r*", "$x", "r 1", "x" * 33, "**"])
def test_robot_id_rejects_key_syntax(bad):
    """A robot id that would break or widen a key expression is refused."""
    with pytest.raises(ValueError):  # noqa: PT011 - any refusal; its wording is not the claim
        keys.RobotKeys(bad)


@pytest.mark.parametrize(("strategy", "enc", "dec"), CODECS)
@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_round_trip(strategy, enc, dec, data):
    """decode(encode(m)) == m for every finite message."""
    m = data.draw(strategy)
    assert dec(enc(m)) == m


def test_payload_is_compact_json_with_t_and_seq():
    """Payloads are compact UTF-8 JSON objects with SI names and a t/seq head."""
    raw = codec.encode_pose(Pose(1.5, 7, 0.1, -0.2, 0.3, 0.04, 0.0))
    assert b" " not in raw
    d = json.loads(raw.decode("utf-8"))
    assert d == {"t": 1.5, "seq": 7, "x": 0.1, "y": -0.2, "yaw": 0.3, "v": 0.04, "omega": 0.0}


@pytest.mark.parametrize(
    ("payload", "field"),
    [
        (b'{"t":1,"seq":1,"left":NaN,"right":0}', None),
        (b'{"t":1,"seq":1,"left":Infinity,"right":0}', None),
        (b'{"t":1,"seq":1,"left":1e999,"right":0}', "left"),
        (b'{"t":1,"seq":1,"left":true,"right":0}', "left"),
        (b'{"t":1,"seq":1,"left":"0.1","right":0}', "left"),
        (b'{"t":1,"seq":-1,"left":0,"right":0}', "seq"),
        (b'{"t":1,"seq":1.5,"left":0,"right":0}', "seq"),
        (b'{"t":1,"left":0,"right":0}', "seq"),
        (b'{"t":1,"seq":1,"left":0}', "right"),
        (b'{"t":1,"seq":1,"left":0,"right":0,"reason":5}', "reason"),
        (b"[1,2]", None),
        (b"\xff\xfe", None),
        (b"", None),
        (b"{" * 100000, None),
    ],
)
def test_decode_wheels_rejects(payload, field):
    """Malformed wheel commands raise DecodeError naming the bad field."""
    with pytest.raises(codec.DecodeError) as info:
        codec.decode_wheels(payload)
    assert info.value.field == field


def test_oversize_payload_rejected():
    """A payload above the size cap is refused before parsing."""
    with pytest.raises(codec.DecodeError):
        codec.decode_record(b'{"t":0,"seq":0,"x":"' + b"a" * codec.MAX_PAYLOAD_BYTES + b'"}')


def test_encode_refuses_nan():
    """A NaN never leaves the process as a payload."""
    with pytest.raises(TransportError):
        codec.encode_wheels(WheelCommand(0.0, 1, math.nan, 0.0))


def test_event_round_trip():
    """An event keeps its kind and body and gains t/seq."""
    raw = codec.encode_event(2.0, 3, "safe_stop", {"reason": "plant_gone"})
    assert codec.decode_event(raw) == {"kind": "safe_stop", "reason": "plant_gone",
                                       "t": 2.0, "seq": 3}


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=10),
    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=8), kids,
                                                              max_size=6),
    max_leaves=8,
)
field_names = st.sampled_from(["t", "seq", "bx", "by", "bz", "yaw", "x", "y", "left",
                               "right", "reason", "faults", "counters", "kind", "tumbled"])
near_valid = st.dictionaries(field_names, json_values, max_size=10)


@pytest.mark.parametrize("dec", DECODERS)
@settings(max_examples=100, deadline=None)
@given(raw=st.binary(max_size=200) | near_valid.map(
    lambda d: json.dumps(d, allow_nan=True).encode()))
def test_decoders_raise_only_decode_error(dec, raw):
    """No input makes a decoder raise anything but DecodeError; accepted values are finite."""
    try:
        out = dec(raw)
    except codec.DecodeError:
        return
    if hasattr(out, "t"):
        assert math.isfinite(out.t)
