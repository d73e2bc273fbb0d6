"""`RuntimePublisher`: a runtime's `runtime/status` at a fixed rate and its events as
they happen, on the robot's keys (`virgo/<robot>/runtime/status`, `.../events`).

An async context manager: `async with RuntimePublisher(...) as pub:` declares the two
publishers and undeclares them on the way out; `async with pub.publishing(hz):` paces the
status around a block and publishes one last status when it ends (the runtime's last
word: wheels at zero, running false).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import AsyncIterator, Mapping
from types import TracebackType
from typing import Any, Protocol

import zenoh

from virgort.errors import VirgortError
from virgort.runtime.clock import Clock, MonotonicClock
from virgort.transport import codec
from virgort.transport.keys import RobotKeys

log = logging.getLogger(__name__)


class StatusSource(Protocol):
    """What the publisher reads: the runtime's status as a JSON-able mapping."""

    def status(self) -> Mapping[str, Any]: ...


class RuntimePublisher:
    """Publishes runtime/status at a fixed rate and each runtime event as it happens.
    Stamps (`t`) and pacing come from `clock` (default: real monotonic time), so it runs
    on the virtual loop too."""

    def __init__(self, session: zenoh.Session, robot_id: str, target: StatusSource,
                 clock: Clock | None = None):
        self.keys = RobotKeys(robot_id)
        self._target = target
        self._clock: Clock = MonotonicClock() if clock is None else clock
        self._status_seq = 0
        self._event_seq = 0
        self._pub_status = session.declare_publisher(self.keys.runtime_status)
        self._pub_events = session.declare_publisher(self.keys.events)

    def publish_event(self, event: Mapping[str, Any]) -> None:
        """Publish one event (callable from the loop; events are rare and small)."""
        self._event_seq += 1
        kind = str(event.get("kind") or event.get("type") or "event")
        try:
            self._pub_events.put(codec.encode_event(self._clock.now(), self._event_seq, kind,
                                                    codec.jsonable(event)))
        except (zenoh.ZError, VirgortError) as exc:
            log.warning("event not published: %s", exc)

    def publish_status(self) -> None:
        self._status_seq += 1
        body = codec.jsonable(self._target.status())
        try:
            self._pub_status.put(codec.encode_record(self._clock.now(), self._status_seq, body))
        except (zenoh.ZError, VirgortError) as exc:
            log.warning("status not published: %s", exc)

    async def run(self, hz: float) -> None:
        """Publish the status `hz` times a second, on a fixed grid, until cancelled."""
        period = 1.0 / hz
        next_t = self._clock.now()
        while True:
            self.publish_status()
            next_t += period
            await self._clock.sleep_until(next_t)

    @contextlib.asynccontextmanager
    async def publishing(self, hz: float) -> AsyncIterator[None]:
        """`run(hz)` for the length of the block, then one last status however it ends."""
        task = asyncio.create_task(self.run(hz), name=f"status:{self.keys.robot_id}")
        try:
            yield
        finally:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task
            self.publish_status()

    def close(self) -> None:
        for p in (self._pub_status, self._pub_events):
            with contextlib.suppress(zenoh.ZError):
                p.undeclare()  # type: ignore[no-untyped-call]  # zenoh stub

    async def __aenter__(self) -> RuntimePublisher:
        return self

    async def __aexit__(self, exc_type: type[BaseException] | None,
                        exc: BaseException | None, tb: TracebackType | None) -> None:
        self.close()
