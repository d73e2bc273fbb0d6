"""The fault proxy itself, through a plain TCP echo server on loopback: the delay it adds
is measured, jitter never reorders, the bandwidth limit holds, a black hole passes
nothing (and releases what it held), a reset closes every connection."""

from __future__ import annotations

import contextlib
import socket
import threading
import time
from collections.abc import Iterator

import pytest

from tests.faultproxy import FaultProxy, LinkFaults
from tests.helpers import wait

pytestmark = pytest.mark.faults


@contextlib.contextmanager
def echo_server() -> Iterator[int]:
    srv = socket.create_server(("127.0.0.1", 0))
    stop = threading.Event()

    def serve(conn: socket.socket) -> None:
        with conn:
            while not stop.is_set():
                try:
                    data = conn.recv(65536)
                except OSError:
                    return
                if not data:
                    return
                conn.sendall(data)

    def accept() -> None:
        while not stop.is_set():
            try:
                conn, _ = srv.accept()
            except OSError:
                return
            threading.Thread(target=serve, args=(conn,), daemon=True).start()

    threading.Thread(target=accept, daemon=True).start()
    try:
        yield srv.getsockname()[1]
    finally:
        stop.set()
        srv.close()


@pytest.fixture
def proxy() -> Iterator[FaultProxy]:
    with echo_server() as port, FaultProxy(port) as px:
        yield px


def connect(px: FaultProxy) -> socket.socket:
    s = socket.create_connection(("127.0.0.1", px.port), timeout=5)
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return s


def recv_exactly(s: socket.socket, n: int) -> bytes:
    out = b""
    while len(out) < n:
        data = s.recv(n - len(out))
        if not data:
            break
        out += data
    return out


def round_trip(s: socket.socket, msg: bytes = b"ping") -> float:
    t0 = time.monotonic()
    s.sendall(msg)
    assert recv_exactly(s, len(msg)) == msg
    return time.monotonic() - t0


def test_a_clean_proxy_adds_almost_nothing(proxy):
    with connect(proxy) as s:
        rtts = sorted(round_trip(s) for _ in range(20))
    assert rtts[10] < 0.005, rtts


def test_delay_each_way_is_added_to_the_round_trip(proxy):
    proxy.set(delay_s=0.05)
    with connect(proxy) as s:
        rtts = [round_trip(s) for _ in range(5)]
    # 50 ms up + 50 ms down; sleep granularity and two cores' scheduling on top.
    assert all(0.1 <= r < 0.13 for r in rtts), rtts


def test_one_direction_only(proxy):
    proxy.set("down", delay_s=0.08)
    with connect(proxy) as s:
        r = round_trip(s)
    assert 0.08 <= r < 0.1, r


def test_jitter_delays_the_stream_but_never_reorders_it(proxy):
    proxy.set(delay_s=0.02, jitter_s=0.01)
    msgs = [f"<{i:05d}>".encode() for i in range(300)]
    with connect(proxy) as s:
        t0 = time.monotonic()
        for m in msgs:
            s.sendall(m)
            time.sleep(0.0005)
        got = recv_exactly(s, sum(map(len, msgs)))
        dt = time.monotonic() - t0
    assert got == b"".join(msgs)
    assert dt >= 0.03  # at least one way's least delay twice (10 ms + 10 ms) and the sends


def test_bandwidth_limit(proxy):
    proxy.set("up", rate_bps=200_000)
    payload = bytes(range(256)) * 200  # 51.2 kB
    with connect(proxy) as s:
        t0 = time.monotonic()
        threading.Thread(target=s.sendall, args=(payload,), daemon=True).start()
        got = recv_exactly(s, len(payload))
        dt = time.monotonic() - t0
    assert got == payload
    assert 0.2 <= dt < 0.4, dt  # 51.2 kB at 200 kB/s: 0.256 s


def test_black_hole_passes_nothing_then_releases_what_it_held(proxy):
    with connect(proxy) as s:
        round_trip(s)
        before = (proxy.stats.bytes_up, proxy.stats.bytes_down)
        proxy.black_hole(True)
        time.sleep(0.02)
        s.sendall(b"held")
        s.settimeout(0.5)
        with pytest.raises(TimeoutError):
            s.recv(16)
        assert (proxy.stats.bytes_up, proxy.stats.bytes_down) == before
        assert proxy.stats.open == 1  # the connection stays open
        proxy.black_hole(False)
        s.settimeout(2)
        assert recv_exactly(s, 4) == b"held"


def test_a_one_way_black_hole(proxy):
    with connect(proxy) as s:
        proxy.black_hole(True, "down")
        s.sendall(b"up")
        assert wait(lambda: proxy.stats.bytes_up == 2, 2)  # reached the echo server
        s.settimeout(0.3)
        with pytest.raises(TimeoutError):
            s.recv(2)  # ...but its echo is held
        assert proxy.stats.bytes_down == 0
        proxy.black_hole(False, "down")
        s.settimeout(2)
        assert recv_exactly(s, 2) == b"up"


def test_black_hole_holds_a_new_connection_too(proxy):
    proxy.black_hole(True)
    with connect(proxy) as s:
        s.sendall(b"x")
        s.settimeout(0.3)
        with pytest.raises(TimeoutError):
            s.recv(1)
        proxy.black_hole(False)
        s.settimeout(2)
        assert s.recv(1) == b"x"


def test_reset_closes_every_connection_and_new_ones_work(proxy):
    a, b = connect(proxy), connect(proxy)
    with a, b:
        round_trip(a)
        round_trip(b)
        proxy.black_hole(True)
        a.sendall(b"lost")
        time.sleep(0.05)
        proxy.reset()
        proxy.black_hole(False)
        for s in (a, b):
            s.settimeout(2)
            with pytest.raises(ConnectionResetError):  # an RST: never the held bytes
                s.recv(16)
    assert proxy.stats.open == 0
    with connect(proxy) as c:
        assert round_trip(c) < 0.05


def test_a_target_that_is_not_there_closes_the_client():
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        dead = probe.getsockname()[1]
    with FaultProxy(dead) as px, connect(px) as s:
        s.settimeout(2)
        with contextlib.suppress(ConnectionResetError):
            assert s.recv(1) == b""


def test_faults_are_checked():
    with pytest.raises(ValueError, match="jitter"):
        LinkFaults(delay_s=0.01, jitter_s=0.02)
    with pytest.raises(ValueError, match="rate"):
        LinkFaults(rate_bps=0)
