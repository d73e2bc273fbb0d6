"""The systemd notify protocol (`virgort.notify`) on sockets the tests open: datagrams to a
path and to an abstract socket, nothing without NOTIFY_SOCKET, no exception when nobody
listens; `supervise` says READY only when ready and pings only while alive; `serve`
says STOPPING=1 when a stop begins; a blocked event loop stops the pings."""

from __future__ import annotations

import asyncio
import logging
import os
import socket
import time
import uuid
from pathlib import Path

import pytest

from tests.helpers import NotifySocket
from virgort import notify
from virgort.cli.run import LoopsAlive, run_state
from virgort.config import VirgoConfig
from virgort.daemon import serve
from virgort.runtime.clock import MonotonicClock
from virgort.runtime.runtime import Runtime
from virgort.runtime.stats import LoopStats
from virgort.sim.plant import InProcessPlant
from virgort.sim.world import SimWorld


def _listener(address: str) -> socket.socket:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind(address)
    s.settimeout(2.0)
    return s


def _drain(s: socket.socket) -> list[list[str]]:
    s.setblocking(False)
    out = []
    while True:
        try:
            out.append(s.recv(4096).decode().split("\n"))
        except BlockingIOError:
            return out


def test_sends_one_datagram_to_a_path(tmp_path: Path):
    """NOTIFY_SOCKET=/path: the fields arrive as one datagram, one per line."""
    path = str(tmp_path / "notify")
    with _listener(path) as s:
        n = notify.Notifier({"NOTIFY_SOCKET": path})
        assert n.send("READY=1", "STATUS=serving r1")
        assert s.recv(4096) == b"READY=1\nSTATUS=serving r1"
        n.close()


def test_sends_to_an_abstract_socket():
    """NOTIFY_SOCKET=@name is the abstract socket `\\0name` (no file anywhere)."""
    name = f"virgort-test-{uuid.uuid4().hex}"
    with _listener("\0" + name) as s:
        n = notify.Notifier({"NOTIFY_SOCKET": "@" + name})
        assert n.send("WATCHDOG=1")
        assert s.recv(4096) == b"WATCHDOG=1"
        n.close()


@pytest.mark.parametrize("env", [{}, {"NOTIFY_SOCKET": ""}, {"NOTIFY_SOCKET": "@"},
                                 {"NOTIFY_SOCKET": "run/notify"}])
def test_without_a_socket_nothing_is_sent(env, monkeypatch):
    """No NOTIFY_SOCKET (or an empty or relative one, as sd_notify(3) refuses): send is a
    no-op; no socket is even made."""
    made = []
    monkeypatch.setattr(notify.socket, "socket", lambda *a: made.append(a))
    n = notify.Notifier(env)
    assert not n.enabled
    assert n.send("READY=1") is False
    assert made == []


def test_an_unreachable_socket_never_raises_and_is_logged_once(tmp_path, caplog):
    """Nobody listens at the path: send returns False, counts, warns once."""
    n = notify.Notifier({"NOTIFY_SOCKET": str(tmp_path / "nobody")})
    with caplog.at_level(logging.WARNING, "virgort.notify"):
        results = [n.send("WATCHDOG=1") for _ in range(3)]
    assert results == [False, False, False] and n.failures == 3
    assert len([r for r in caplog.records if "sd_notify" in r.message]) == 1
    n.close()


@pytest.mark.parametrize(("env", "period"), [
    ({"WATCHDOG_USEC": "2000000"}, 1.0),
    ({"WATCHDOG_USEC": "400000", "WATCHDOG_PID": str(os.getpid())}, 0.2),
    ({"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": "1"}, None),  # meant for another
    ({}, None),
    ({"WATCHDOG_USEC": "0"}, None),
    ({"WATCHDOG_USEC": "soon"}, None),
])
def test_watchdog_period_is_half_of_watchdog_usec_for_this_pid(env, period):
    assert notify.watchdog_period(env) == period


def test_supervise_says_ready_once_ready_and_pings_only_while_alive(tmp_path):
    """Not ready: STATUS, pings with EXTEND_TIMEOUT_USEC, no READY. Ready: READY=1 once,
    the new STATUS. `alive()` false: no WATCHDOG=1 (but STATUS still)."""
    path = str(tmp_path / "notify")
    flags = {"ready": False, "alive": True}

    async def main(s: socket.socket) -> list[list[list[str]]]:
        stop = asyncio.Event()
        n = notify.Notifier({"NOTIFY_SOCKET": path})
        task = asyncio.create_task(notify.supervise(
            n, stop, lambda: (flags["ready"], "ready" if flags["ready"] else "waiting"),
            lambda: flags["alive"], period=0.05))
        phases = []
        for change in ({}, {"ready": True}, {"alive": False}):
            flags.update(change)
            await asyncio.sleep(0.3)
            phases.append(_drain(s))
        stop.set()
        await asyncio.wait_for(task, 1.0)
        return phases

    with _listener(path) as s:
        waiting, ready, dead = asyncio.run(main(s))
    flat = [f for msg in waiting for f in msg]
    assert "READY=1" not in flat and flat[0] == "STATUS=waiting"
    assert flat.count("WATCHDOG=1") >= 3 and "EXTEND_TIMEOUT_USEC=200000" in flat
    flat = [f for msg in ready for f in msg]
    assert flat.count("READY=1") == 1 and "STATUS=ready" in flat
    assert flat.count("WATCHDOG=1") >= 3 and not any("EXTEND" in f for f in flat)
    assert [f for msg in dead for f in msg if f == "WATCHDOG=1"] == []


def test_serve_says_stopping_when_a_stop_begins(tmp_path, monkeypatch):
    """`serve` (every daemon): READY=1 for a daemon with no readiness of its own, then
    STOPPING=1 before `on_stop` runs."""
    path = str(tmp_path / "notify")
    monkeypatch.setenv("NOTIFY_SOCKET", path)
    monkeypatch.delenv("WATCHDOG_USEC", raising=False)
    seen_at_stop: list[list[list[str]]] = []

    async def main(s: socket.socket) -> None:
        async def part() -> None:
            await asyncio.sleep(0.2)

        await serve({"p": part()}, name="t", signals=(),
                    on_stop=lambda: seen_at_stop.append(_drain(s)))

    with _listener(path) as s:
        asyncio.run(main(s))
    (msgs,) = seen_at_stop
    assert msgs[0][0] == "READY=1" and msgs[-1][0] == "STOPPING=1", msgs


class _Rt:
    """What `LoopsAlive` reads of a Runtime: `running` and the loops' `stats`."""

    def __init__(self) -> None:
        self.running = True
        self.stats = {name: LoopStats(name, 100.0) for name in LoopsAlive.LOOPS}

    def tick(self, *loops: str) -> None:
        for name in loops or LoopsAlive.LOOPS:
            self.stats[name].record(0.0, 0.0)


def test_run_is_alive_only_while_every_periodic_loop_of_every_robot_ticks():
    """One loop stuck in an await (the others and the event loop still running) stops
    the pings as a frozen process does; so does a runtime that no longer runs."""
    a, b = _Rt(), _Rt()
    alive = LoopsAlive([a, b])  # type: ignore[list-item]
    assert alive()  # first look: nothing to compare with yet
    a.tick(); b.tick()  # noqa: E702
    assert alive()
    a.tick(); b.tick("commander", "controller")  # noqa: E702  (b's drivetrain is stuck)
    assert not alive()
    a.tick(); b.tick()  # noqa: E702
    assert alive()
    assert not alive()  # nothing ticked since
    a.tick(); b.tick(); b.running = False  # noqa: E702
    assert not alive()
    assert not LoopsAlive([])()  # no runtime yet: nothing vouches for the loops


def test_a_blocked_event_loop_stops_the_pings_though_its_threads_run(monkeypatch):
    """A real runtime (in-process plant, real time) under `serve`, as `virgort run` has
    it: its drivetrain tick blocks the event loop for 0.6 s once. No WATCHDOG=1 in
    that time (a pinger on a thread of its own would go on), pings before and after;
    READY=1 (the plant link is up) and STOPPING=1 at the end."""
    n = NotifySocket()
    monkeypatch.setenv("NOTIFY_SOCKET", n.path)
    monkeypatch.setenv("WATCHDOG_USEC", "200000")  # pings every 0.1 s
    monkeypatch.delenv("WATCHDOG_PID", raising=False)
    cfg = VirgoConfig()
    world = SimWorld(cfg)
    world.add_robot("r1", 0.0, 0.0, 0.0)
    clock = MonotonicClock()
    rt = Runtime(cfg, InProcessPlant(world, "r1", clock), clock)
    tick, frozen = rt._drivetrain_tick, []

    def drivetrain(now: float) -> None:
        tick(now)
        if not frozen and now - rt.safety.started_at > 1.0:
            frozen.append(time.monotonic())
            time.sleep(0.6)  # the whole loop stands still; Zenoh-like threads do not
            frozen.append(time.monotonic())

    rt._drivetrain_tick = drivetrain  # type: ignore[method-assign]

    async def main() -> None:
        await serve({"robot": rt.run()}, name="run", signals=(), graceful=True,
                    on_stop=rt.shutdown, duration_s=2.5,
                    state=lambda: run_state([cfg], [rt]), alive=LoopsAlive([rt]))

    try:
        asyncio.run(main())
        time.sleep(0.1)
    finally:
        n.close()
    start, end = frozen
    pings = n.times("WATCHDOG=1")
    assert n.times("READY=1") and n.times("STOPPING=1")
    assert len(n.times("WATCHDOG=1", 0, start)) >= 5
    assert n.times("WATCHDOG=1", start + 0.02, end) == [], (start, end, pings)
    assert len(n.times("WATCHDOG=1", end)) >= 5
