"""Errors keep their parts (issue 11, M5): `message`, `source`, `field`, `code` are
attributes, `str()` builds the prefix, so nothing has to cut a message back out of a
string. The one-line texts users see are unchanged."""

from __future__ import annotations

import pickle

import pytest

from tests.test_commands import Rig
from virgort import errors
from virgort.config import CommandsConfig, build_config
from virgort.errors import CommandError, ConfigError, ScenarioError, UsageError
from virgort.transport.codec import DecodeError, decode_mag, loads
from virgort.transport.commands import error_reply, parse_reply


@pytest.mark.parametrize(("exc", "text"), [
    (ConfigError("bad", source="a.toml", field="x.y"), "a.toml: x.y: bad"),
    (ConfigError("bad", source="a.toml"), "a.toml: bad"),
    (ConfigError("bad", field="x.y"), "x.y: bad"),
    (ConfigError("bad"), "bad"),
    (ScenarioError("bad", source="s.toml", field="robot.x_m"), "s.toml: robot.x_m: bad"),
    (CommandError("bad_request", "outside ±2 m", field="x_m"), "bad_request: outside ±2 m"),
    (DecodeError("missing", field="t"), "t: missing"),
    (DecodeError("payload is not UTF-8"), "payload is not UTF-8"),
    (UsageError("--mission: an id ≥ 0 expected", field="mission"),
     "--mission: an id ≥ 0 expected"),
])
def test_str_is_the_prefix_and_the_message(exc: errors.VirgortError, text: str) -> None:
    assert str(exc) == text
    assert exc.message in text and text.endswith(exc.message)  # type: ignore[attr-defined]


def test_re_sourcing_keeps_the_message_whole() -> None:
    """A message that itself holds `: ` survives being given a new source (the old
    string surgery, `split(": ", 1)[-1]`, cut such messages short)."""
    inner = ConfigError("expected a: b", field="sim.duration_s")
    outer = ConfigError(inner.message, source="--set x", field=inner.field)
    assert str(outer) == "--set x: sim.duration_s: expected a: b"
    cmd = CommandError("bad_request", "usage: goto X Y")
    assert cmd.message == "usage: goto X Y"


def test_parts_survive_pickling() -> None:
    """Batch workers send errors across processes."""
    for exc in (ConfigError("bad", source="a.toml", field="x"),
                CommandError("busy", "retry: later", field="verb"),
                DecodeError("not finite", field="x_m"), UsageError("no", field="robot")):
        back = pickle.loads(pickle.dumps(exc))
        assert str(back) == str(exc) and vars(back) == vars(exc)


def test_a_config_error_names_source_and_field() -> None:
    with pytest.raises(ConfigError) as info:
        build_config({"controller": {"cruise_speed_mps": "fast"}}, source="my.toml")
    e = info.value
    assert e.source == "my.toml" and e.field == "controller.cruise_speed_mps"
    assert str(e) == f"my.toml: controller.cruise_speed_mps: {e.message}"


def test_a_decode_error_names_its_field() -> None:
    with pytest.raises(DecodeError) as info:
        decode_mag(b'{"t": 1.0, "seq": 1}')
    assert info.value.field is not None and info.value.message == "missing"
    with pytest.raises(DecodeError) as info:
        loads(b"\xff")
    assert info.value.field is None and str(info.value) == "payload is not UTF-8"


def test_a_command_reply_carries_the_bare_message() -> None:
    """The wire's `error.message` has no `code:` prefix (the code has its own field)."""
    exc = CommandError("estopped", "emergency stop is latched; send reset first")
    reply = parse_reply(error_reply(exc.code, exc.message, exc.field))
    assert reply["error"] == {"code": "estopped", "field": None,
                              "message": "emergency stop is latched; send reset first"}


def test_no_unused_error_types() -> None:
    """`SafetyStop` and `TumbleError` were never raised; they are gone."""
    assert not hasattr(errors, "SafetyStop") and not hasattr(errors, "TumbleError")


@pytest.mark.zenoh
def test_a_command_server_reply_message_has_no_code_prefix() -> None:
    """Both reply paths over a real loopback session: a request refused on Zenoh's
    thread (bad bounds) and one refused on the loop (motion while e-stopped). The
    message is `exc.message`, with no `code:` in front (the code is its own field)."""
    rig = Rig(CommandsConfig(rate_limit_hz=1e6, burst=1_000_000, bounds_m=1.0))
    try:
        bad = rig.call("goto", {"x_m": 5.0, "y_m": 0.0})["error"]
        assert bad == {"code": "bad_request", "field": "x_m", "message": "outside ±1.0 m"}
        assert rig.call("estop")["ok"] is True
        held = rig.call("goto", {"x_m": 0.1, "y_m": 0.0})["error"]
        assert held == {"code": "estopped", "field": None,
                        "message": "emergency stop is latched; send reset first"}
    finally:
        rig.close()
