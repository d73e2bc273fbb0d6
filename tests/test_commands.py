"""Remote commands over real Zenoh on loopback, against a fake runtime: replies,
validation, e-stop latch, rate limiting and a property-based fuzz of the endpoint."""

from __future__ import annotations

import asyncio
import json
import math
import os
import threading
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from virgort.config import CommandsConfig
from virgort.errors import CommandError, ConfigError
from virgort.transport import client
from virgort.transport.commands import CommandServer, TokenBucket
from virgort.transport.keys import VERBS
from virgort.transport.session import free_tcp_port, loopback_pair, open_session

pytestmark = pytest.mark.zenoh

CODES = {"bad_request", "unknown_verb", "busy", "estopped", "internal"}


class FakeRuntime:
    """The Runtime's command surface, recording what it was asked (loop thread only)."""

    def __init__(self):
        self.calls: list[tuple] = []
        self.estopped = False
        self.params = {"cruise_speed_mps": 0.05}

    def goto(self, x, y):
        self.calls.append(("goto", x, y))

    def set_waypoints(self, points):
        self.calls.append(("waypoints", list(points)))

    def stop(self):
        self.calls.append(("stop",))

    def resume(self):
        self.calls.append(("resume",))

    def estop(self):
        self.estopped = True
        self.calls.append(("estop",))

    def reset(self):
        self.estopped = False
        self.calls.append(("reset",))

    def status(self):
        return {"mode": "idle", "estop": self.estopped, "mission": {"state": "idle"},
                "age": math.inf}

    def reset_stats(self):
        self.calls.append(("reset_stats",))

    def get_params(self):
        return dict(self.params)

    def set_params(self, changes):
        for k, v in changes.items():
            if k not in self.params:
                raise ConfigError("unknown parameter", field=k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
                raise ConfigError("must be a positive number", field=k)
        self.params.update(changes)
        return dict(self.params)


class Rig:
    """A command server on its own loop thread plus a client session."""

    def __init__(self, cfg: CommandsConfig, robot="r1"):
        self.robot = robot
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self.thread.start()
        a, b = loopback_pair(free_tcp_port())
        self.s_server = open_session(a)
        self.s_client = open_session(b)
        self.fake = FakeRuntime()
        self.server = CommandServer(self.s_server, robot, self.fake, cfg, self.loop)
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:  # wait until the queryable is reachable
            try:
                self.call("status", timeout_s=0.5)
                break
            except CommandError:
                time.sleep(0.05)

    def call(self, verb, body=None, raw=None, timeout_s=2.0):
        return client.call(self.s_client, self.robot, verb, body, raw=raw, timeout_s=timeout_s)

    def close(self):
        self.server.close()
        self.s_client.close()
        self.s_server.close()
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(2)
        self.loop.close()


@pytest.fixture(scope="module")
def rig():
    r = Rig(CommandsConfig(rate_limit_hz=1e6, burst=1_000_000, max_waypoints=1000,
                           bounds_m=10.0))
    yield r
    r.close()


def test_goto_reaches_runtime(rig):
    """A valid goto is acknowledged and calls Runtime.goto with the numbers sent."""
    rep = rig.call("goto", {"x_m": 0.5, "y_m": -0.2})
    assert rep["ok"] is True
    assert rig.fake.calls[-1] == ("goto", 0.5, -0.2)


def test_every_verb_answers(rig):
    """Each documented verb gets an ok reply with an empty or valid body."""
    bodies = {"goto": {"x_m": 0, "y_m": 0}, "waypoints": {"points": [{"x_m": 1, "y_m": 1}]},
              "config": {}}
    for verb in VERBS:
        rep = rig.call(verb, bodies.get(verb))
        assert rep["ok"] is True, (verb, rep)
    rig.call("reset")
    assert rig.call("status")["data"]["age"] is None  # inf became null: valid JSON


@pytest.mark.parametrize(
    ("verb", "body", "code", "field"),
    [
        ("goto", {"x_m": 20.0, "y_m": 0}, "bad_request", "x_m"),
        ("goto", {"x_m": "1", "y_m": 0}, "bad_request", "x_m"),
        ("goto", {"x_m": 1}, "bad_request", "y_m"),
        ("goto", {"x_m": 1, "y_m": 0, "z": 1}, "bad_request", "z"),
        ("waypoints", {"points": []}, "bad_request", "points"),
        ("waypoints", {"points": [{"x_m": 0, "y_m": 0}] * 1001}, "bad_request", "points"),
        ("waypoints", {"points": [{"x_m": 0, "y_m": 0}, {"x_m": 0, "y_m": -11}]},
         "bad_request", "points.1.y_m"),
        ("config", {"set": {"nope": 1}}, "bad_request", "nope"),
        ("fly", {}, "unknown_verb", "verb"),
    ],
)
def test_bad_requests_get_typed_errors(rig, verb, body, code, field):
    """Invalid requests are refused with the right code and the offending field."""
    n = len(rig.fake.calls)
    rep = rig.call(verb, body)
    assert rep["ok"] is False
    assert rep["error"]["code"] == code
    assert rep["error"]["field"] == field
    assert len(rig.fake.calls) == n


@pytest.mark.parametrize("raw", [b"{not json", b'{"x_m":NaN,"y_m":0}',
                                 b'{"x_m":Infinity,"y_m":0}', b"\xff", b"[1,2]", b"null"])
def test_garbage_payloads(rig, raw):
    """Non-JSON, NaN/Infinity and non-object payloads are bad_request, never silence."""
    rep = rig.call("goto", raw=raw)
    assert rep["error"]["code"] == "bad_request"


def test_huge_waypoint_list_rejected(rig):
    """10,000 waypoints are refused (size cap or count) and the server keeps answering."""
    pts = [{"x_m": i * 1e-3, "y_m": 0.0} for i in range(10_000)]
    rep = rig.call("waypoints", {"points": pts})
    assert rep["error"]["code"] == "bad_request"
    assert rep["error"]["field"] in ("points", "payload")
    assert rig.call("status")["ok"] is True


def test_estop_latches_until_reset(rig):
    """After estop, motion verbs answer 'estopped' until reset; then goto works again."""
    assert rig.call("estop")["ok"]
    for verb, body in [("goto", {"x_m": 1, "y_m": 1}), ("resume", None),
                       ("waypoints", {"points": [{"x_m": 1, "y_m": 1}]})]:
        assert rig.call(verb, body)["error"]["code"] == "estopped"
    assert rig.call("stop")["ok"]  # stopping is always allowed
    assert rig.call("reset")["ok"]
    assert rig.call("goto", {"x_m": 1, "y_m": 1})["ok"]


def test_config_get_and_set(rig):
    """config with no body returns the parameters; with set it changes and returns them."""
    assert rig.call("config")["data"]["cruise_speed_mps"] == rig.fake.params["cruise_speed_mps"]
    rep = rig.call("config", {"set": {"cruise_speed_mps": 0.03}})
    assert rep["data"]["cruise_speed_mps"] == 0.03


def test_token_bucket_table():
    """The bucket allows `burst` at once, then `rate` per second."""
    t = [0.0]
    b = TokenBucket(rate=10.0, burst=3, now=lambda: t[0])
    assert [b.take() for _ in range(4)] == [True, True, True, False]
    t[0] = 0.1
    assert [b.take(), b.take()] == [True, False]
    t[0] = 10.0
    assert sum(b.take() for _ in range(10)) == 3


def test_flood_is_rate_limited_and_loop_keeps_time():
    """A query flood gets 'busy' beyond the burst and does not stall a 100 Hz loop task."""
    r = Rig(CommandsConfig(rate_limit_hz=20.0, burst=5))
    gaps: list[float] = []
    stop = threading.Event()

    async def ticker():
        last = time.monotonic()
        while not stop.is_set():
            await asyncio.sleep(0.01)
            now = time.monotonic()
            gaps.append(now - last)
            last = now

    fut = asyncio.run_coroutine_threadsafe(ticker(), r.loop)
    try:
        # The bucket refills by time alone (burst / rate = 0.25 s) after the rig's
        # readiness probes took tokens; there is no event to wait for.
        time.sleep(5 / 20.0 + 0.05)
        codes = []
        t0 = time.monotonic()
        for _ in range(200):
            rep = r.call("goto", {"x_m": 0.1, "y_m": 0.1})
            codes.append("ok" if rep["ok"] else rep["error"]["code"])
        elapsed = time.monotonic() - t0
        stop.set()
        fut.result(2)
    finally:
        r.close()
    assert set(codes) <= {"ok", "busy"}
    allowed = 5 + 20.0 * elapsed + 1
    assert 5 <= codes.count("ok") <= allowed
    assert codes.count("busy") >= 200 - allowed
    # The loop keeps time: percentiles, so one scheduling hiccup on a loaded 2-core
    # machine does not fail it, but a loop blocked by the flood does.
    gaps.sort()
    p50, p99 = gaps[len(gaps) // 2], gaps[int(len(gaps) * 0.99)]
    assert p50 < 0.03 and p99 < 0.1, f"loop gaps p50 {p50:.3f} s, p99 {p99:.3f} s"
    assert gaps[-1] < 1.0, f"loop stalled {gaps[-1]:.3f} s"


# ---------------------------------------------------------------------------
# Property-based fuzz of the endpoint

numbers = st.one_of(st.floats(), st.integers(), st.booleans(), st.text(max_size=5), st.none())
point = st.dictionaries(st.sampled_from(["x_m", "y_m", "z"]), numbers, max_size=3)
bodies = st.one_of(
    st.fixed_dictionaries({"x_m": numbers, "y_m": numbers}),
    st.fixed_dictionaries({"points": st.lists(point, max_size=5)}),
    st.fixed_dictionaries({"set": st.dictionaries(st.text(max_size=8), numbers, max_size=3)}),
    st.dictionaries(st.text(max_size=6), numbers, max_size=4),
    st.lists(numbers, max_size=3),
    numbers,
)
payloads = st.one_of(
    bodies.map(lambda b: json.dumps(b, allow_nan=True).encode()),
    st.binary(max_size=64),
    st.just(json.dumps({"points": [{"x_m": 0, "y_m": 0}] * 10_000}).encode()),
)
verbs = st.one_of(st.sampled_from(VERBS), st.from_regex(r"[a-z][a-z0-9_-]{0,10}",
                                                         fullmatch=True))


def _fuzz_once(rig, verb, raw):
    rig.fake.estopped = False
    n = len(rig.fake.calls)
    rep = rig.call(verb, raw=raw)
    if rep["ok"]:
        # What an accepted command reached the runtime with is finite and in bounds.
        for call in rig.fake.calls[n:]:
            if call[0] == "goto":
                assert all(math.isfinite(v) and abs(v) <= 10.0 for v in call[1:])
            if call[0] == "waypoints":
                assert 1 <= len(call[1]) <= 1000
                assert all(math.isfinite(c) and abs(c) <= 10.0 for p in call[1] for c in p)
    else:
        assert rep["error"]["code"] in CODES
        assert rep["error"]["code"] != "internal", rep
        assert verb in VERBS or rep["error"]["code"] == "unknown_verb"
        if rep["error"]["code"] != "estopped":
            assert len(rig.fake.calls) == n


FUZZ = settings(max_examples=1000, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])


@FUZZ
@given(verb=verbs, raw=payloads)
def test_fuzz_endpoint(rig, verb, raw):
    """≥1,000 random requests each get a well-formed reply; accepted ones are valid."""
    _fuzz_once(rig, verb, raw)


@pytest.mark.fuzz_long
@pytest.mark.skipif(os.environ.get("VIRGORT_FUZZ_LONG") != "1",
                    reason="set VIRGORT_FUZZ_LONG=1 for the 10,000-case fuzz")
@settings(FUZZ, max_examples=10_000)
@given(verb=verbs, raw=payloads)
def test_fuzz_endpoint_long(rig, verb, raw):
    """≥10,000 random requests each get a well-formed reply (opt-in)."""
    _fuzz_once(rig, verb, raw)


def test_server_alive_after_fuzz(rig):
    """After everything above, the endpoint still answers status."""
    assert rig.call("status")["ok"] is True


def test_status_can_reset_task_stats(rig) -> None:
    """`status {"reset_stats": true}` answers the status, then resets the statistics;
    a wrong type for the flag is a bad_request naming it."""
    assert rig.call("status", {"reset_stats": True})["ok"] is True
    assert ("reset_stats",) in rig.fake.calls
    bad = rig.call("status", {"reset_stats": "yes"})
    assert bad["ok"] is False and bad["error"]["field"] == "reset_stats"


@pytest.mark.parametrize("verb", ["estop", "stop"])
@pytest.mark.parametrize("raw", [b"{not json", b'{"force": true}', b"\xff\xfe", b"[1]"])
def test_a_malformed_stop_still_stops(rig, verb, raw):
    """A stop takes no arguments: whatever its payload, it is executed and answered ok
    (an e-stop must always get through)."""
    n = len(rig.fake.calls)
    rep = rig.call(verb, raw=raw)
    assert rep["ok"] is True, rep
    assert rig.fake.calls[n:] == [(verb,)]
    rig.call("reset")
