"""The systemd notify protocol (`sd_notify`), spoken by every daemon under `serve`.

Under a `Type=notify` unit systemd passes `NOTIFY_SOCKET` (a path, or an abstract socket
written `@name`) and, with `WatchdogSec=`, `WATCHDOG_USEC`/`WATCHDOG_PID`. A message is
one datagram of `KEY=value` lines; without `NOTIFY_SOCKET` nothing is sent. A send that
fails never reaches the daemon: it is logged once and counted (`failures`).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import socket
import time
from collections.abc import Callable, Mapping

log = logging.getLogger("virgort.notify")

READY_POLL_S = 0.05  # how often readiness is looked at while a daemon is not ready
STATUS_POLL_S = 0.5  # ... and its status line once it is (with no watchdog to pace it)
StateFn = Callable[[], tuple[bool, str]]  # () -> (ready, status line)


class Notifier:
    """One daemon's line to systemd (or to a test's socket): `send("READY=1", ...)`."""

    def __init__(self, env: Mapping[str, str] | None = None) -> None:
        env = os.environ if env is None else env
        where = env.get("NOTIFY_SOCKET", "")
        # "@name" is Linux's abstract namespace: a leading NUL byte on the wire.
        self.address = "\0" + where[1:] if where.startswith("@") else where
        # As sd_notify(3): an absolute path or an abstract name, else nothing is sent.
        self.enabled = where.startswith("/") or (where.startswith("@") and len(where) > 1)
        if where and not self.enabled:
            log.warning("NOTIFY_SOCKET=%r is neither /path nor @name: not notifying", where)
        self.failures = 0
        self._sock: socket.socket | None = None

    def send(self, *fields: str) -> bool:
        """Send `fields` as one datagram; True when it went out. Never raises and never
        blocks: a full receiver drops the message (a failure) instead of stalling."""
        if not self.enabled or not fields:
            return False
        try:
            if self._sock is None:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
                self._sock.setblocking(False)
            self._sock.sendto("\n".join(fields).encode(), self.address)
        except (OSError, ValueError) as exc:  # ValueError: a NUL inside a path
            self.failures += 1
            if self.failures == 1:
                log.warning("sd_notify to %r failed: %s (further failures not logged)",
                            self.address.replace("\0", "@"), exc)
            return False
        return True

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None


def watchdog_period(env: Mapping[str, str] | None = None,
                    pid: int | None = None) -> float | None:
    """Seconds between `WATCHDOG=1` pings (half of `WATCHDOG_USEC`, as sd_notify(3)
    advises), or None: no watchdog, or it is meant for another process (`WATCHDOG_PID`)."""
    env = os.environ if env is None else env
    owner = env.get("WATCHDOG_PID", "")
    if owner and owner != str(os.getpid() if pid is None else pid):
        return None
    try:
        usec = int(env.get("WATCHDOG_USEC", ""))
    except ValueError:
        return None
    return usec / 2e6 if usec > 0 else None


async def supervise(notifier: Notifier, stop: asyncio.Event, state: StateFn,
                    alive: Callable[[], bool] | None = None,
                    period: float | None = None) -> None:
    """Tell systemd how the daemon is, until `stop`: `STATUS=` whenever `state()`'s line
    changes, `READY=1` the first time it says ready, and with a watchdog `period` a
    `WATCHDOG=1` every `period` s for which `alive()` holds (None: the event loop runs,
    i.e. this task does). Before READY each ping also extends the start timeout by two
    periods, so a daemon that waits long for its robot is not killed while it is alive.

    A task of the daemon's own loop: when the loop freezes the pings stop with it."""
    if not notifier.enabled:
        await stop.wait()
        return
    ready, said = False, ""
    next_ping = time.monotonic()
    while not stop.is_set():
        is_ready, line = state()
        fields = [] if line == said else [f"STATUS={line}"]
        said = line
        if is_ready and not ready:
            ready = True
            fields.insert(0, "READY=1")
        now = time.monotonic()
        # A quarter period of slack: a wake-up a hair early must not skip a ping (two
        # skipped in a row are a watchdog timeout).
        if period is not None and now >= next_ping - period / 4:
            next_ping = now + period
            if alive is None or alive():
                fields.append("WATCHDOG=1")
                if not ready:
                    fields.append(f"EXTEND_TIMEOUT_USEC={int(4 * period * 1e6)}")
        notifier.send(*fields)
        tick = (period or STATUS_POLL_S) if ready else READY_POLL_S
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(stop.wait(), tick)


def stopping(notifier: Notifier, line: str = "stopping") -> None:
    """`STOPPING=1`: shutdown has begun (systemd stops the watchdog, starts the stop
    timeout)."""
    notifier.send("STOPPING=1", f"STATUS={line}")
