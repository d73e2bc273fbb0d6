"""The notify protocol from real daemons, on a socket the test opens as systemd would:
`virgort run` says READY=1 only once its plant is up, pings WATCHDOG=1 at half of
WATCHDOG_USEC, stops pinging while frozen (SIGSTOP; the plant's 200 ms watchdog has
stopped the wheels long before systemd's deadline), and says STOPPING=1 on SIGTERM;
`virgort bridge` says READY=1 only once its serial port opens."""

from __future__ import annotations

import itertools
import signal
import statistics
import time
from collections.abc import Iterator

import pytest

from tests.helpers import NotifySocket, Procs, Watch, hub_endpoint, ready, start_bridge, wait

pytestmark = [pytest.mark.zenoh, pytest.mark.slow]

WATCHDOG_USEC = 600_000  # pings every 0.3 s (systemd would kill after 0.6 s without one)
SHIPPED_EARLIEST_KILL_S = 1.0  # WatchdogSec=2s minus a 1 s ping period


@pytest.fixture
def notify_socket() -> Iterator[NotifySocket]:
    n = NotifySocket()
    try:
        yield n
    finally:
        n.close()


def test_run_ready_after_plant_watchdog_pings_stop_when_frozen(notify_socket):
    n = notify_socket
    p = Procs(run_env={"NOTIFY_SOCKET": n.path, "WATCHDOG_USEC": str(WATCHDOG_USEC)},
              sim=False)
    try:
        # No plant yet: alive (pings, each extending the start timeout), not READY.
        assert wait(lambda: len(n.times("WATCHDOG=1")) >= 5, 20), n.got
        time.sleep(1.0)
        assert n.times("READY=1") == [], n.got
        assert any("r1 waiting for its plant" in s for s in n.statuses()), n.statuses()
        assert n.times(f"EXTEND_TIMEOUT_USEC={2 * WATCHDOG_USEC}"), n.got
        t_sim = time.monotonic()
        p.start_sim()
        assert wait(lambda: n.times("READY=1"), 20), n.got
        (t_ready,) = n.times("READY=1")
        assert t_ready > t_sim
        assert "r1 plant link up" in n.statuses()[-1] or "r1 held" in n.statuses()[-1]

        # The pings' rate: every WATCHDOG_USEC / 2.
        t0 = time.monotonic()
        time.sleep(3.0)
        pings = n.times("WATCHDOG=1", t0, time.monotonic())
        gaps = [b - a for a, b in itertools.pairwise(pings)]
        period = WATCHDOG_USEC / 2e6
        print(f"\nREADY {t_ready - t_sim:.2f} s after the sim started; {len(pings)} pings "
              f"in 3 s, gap median {statistics.median(gaps) * 1e3:.0f} ms, "
              f"max {max(gaps) * 1e3:.0f} ms")
        assert 0.8 * period < statistics.median(gaps) < 1.2 * period, gaps
        assert max(gaps) < 2 * period, gaps  # never a gap systemd would kill for

        # Frozen mid-motion: the pings stop, and the plant's watchdog stops the wheels
        # well before systemd's deadline (the last ping + WATCHDOG_USEC).
        with p.session() as s:
            w = Watch(s, "r1")
            ready(p)
            assert p.cmd("goto", "0.6", "0.0").returncode == 0
            assert wait(w.moving, 10), "robot never moved"
            run = p.procs["run"]
            t_stop = time.monotonic()
            run.send_signal(signal.SIGSTOP)
            time.sleep(1.5)
            t_cont = time.monotonic()
            run.send_signal(signal.SIGCONT)
            assert wait(lambda: n.times("WATCHDOG=1", t_cont), 3), "pings never resumed"
            wd = w.watchdog_stop_after(t_stop)
        last = max(n.times("WATCHDOG=1", 0, t_stop + 0.05))
        frozen = n.times("WATCHDOG=1", t_stop + 0.05, t_cont)
        silence = min(n.times("WATCHDOG=1", t_cont)) - last
        print(f"frozen 1.5 s: {len(frozen)} pings, {silence:.2f} s without one (systemd "
              f"fires after {WATCHDOG_USEC / 1e6} s); the plant's watchdog stopped the "
              f"wheels {wd if wd is None else round(wd, 3)} s after SIGSTOP")
        assert frozen == [], frozen
        assert silence > WATCHDOG_USEC / 1e6  # systemd would have killed it
        # The shipped unit (WatchdogSec=2s, pings every 1 s) fires 1 s after a freeze at
        # the earliest; the plant's 200 ms watchdog has stopped the wheels by then.
        assert wd is not None and wd < SHIPPED_EARLIEST_KILL_S, wd

        # SIGTERM: STOPPING=1, then exit 0.
        t_term = time.monotonic()
        run.send_signal(signal.SIGTERM)
        rc = run.wait(10)
        assert rc == 0
        assert wait(lambda: n.times("STOPPING=1", t_term), 2), n.got[-5:]
    finally:
        p.close()


@pytest.mark.hil
def test_bridge_ready_only_once_its_serial_port_opens(notify_socket, tmp_path):
    """The bridge is given a port that is not there yet (a symlink made later): STATUS
    says it waits, no READY; READY=1 once the port exists and opens."""
    n = notify_socket
    link = tmp_path / "tty"
    pty: list[str] = []

    def later(path: str) -> str:
        pty.append(path)
        return str(link)

    fw, br = start_bridge([], hub_endpoint(), "hil9", serial=later,
                          env={"NOTIFY_SOCKET": n.path, "WATCHDOG_USEC": str(WATCHDOG_USEC)})
    try:
        assert wait(lambda: any("waiting for serial" in s for s in n.statuses()), 20), n.got
        time.sleep(1.0)
        assert n.times("READY=1") == [] and n.times("WATCHDOG=1"), n.got
        t_port = time.monotonic()
        link.symlink_to(pty[0])
        assert wait(lambda: n.times("READY=1"), 15), n.got
        assert n.times("READY=1")[0] > t_port
        assert n.statuses()[-1] == f"serial {link} open"
        br.send_signal(signal.SIGTERM)
        assert br.wait(10) == 0
        assert n.times("STOPPING=1")
    finally:
        br.kill()
        fw.send_signal(signal.SIGINT)
        fw.communicate(timeout=5)
        br.communicate(timeout=5)
