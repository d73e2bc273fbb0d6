"""`Fleet`: several robots over one Zenoh session — a `Robot` each, commands to all of
them at once, and merged streams from one wildcard subscriber each."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Awaitable, Callable, Iterable, Iterator
from typing import TYPE_CHECKING, Any

import zenoh

from virgort.client import bridge
from virgort.client.errors import ClientClosed, ProtocolError
from virgort.client.robot import Robot
from virgort.client.streams import event_record, pose_record, status_record
from virgort.errors import TransportError, VirgortError
from virgort.transport.keys import ROOT, RUNTIME_EVENTS, RUNTIME_STATUS, STATE_POSE, robot_of

if TYPE_CHECKING:
    from virgort.client.wire import RuntimeEvent
    from virgort.messages import Pose
    from virgort.runtime.status import RuntimeStatus


class Fleet:
    """Robots sharing one session. ``fleet["r1"]`` is that robot's `Robot`.

    Parameters
    ----------
    session : zenoh.Session
        An open session (not closed by the fleet).
    robot_ids : iterable of str
        The robots, each id once.
    reply_timeout : float
        Default time to wait for a command's reply, s.
    """

    def __init__(self, session: zenoh.Session, robot_ids: Iterable[str], *,
                 reply_timeout: float = 3.0) -> None:
        ids = list(robot_ids)
        if not ids or len(set(ids)) != len(ids):
            raise ValueError(f"a fleet needs distinct robot ids, got {ids}")
        self._session = session
        self._robots = {rid: Robot(session, rid, reply_timeout=reply_timeout) for rid in ids}
        self._feeds: set[bridge.Feed] = set()
        self._closed = False

    async def start(self) -> None:
        """Start every robot's subscriptions (called by `connect_fleet`)."""
        for r in self._robots.values():
            await r.start()

    async def close(self) -> None:
        """Close every robot (see `Robot.close`)."""
        self._closed = True
        for feed in list(self._feeds):
            feed.close()
        for r in self._robots.values():
            await r.close()

    def __getitem__(self, robot_id: str) -> Robot:
        return self._robots[robot_id]

    def __iter__(self) -> Iterator[Robot]:
        return iter(self._robots.values())

    def __len__(self) -> int:
        return len(self._robots)

    @property
    def robot_ids(self) -> tuple[str, ...]:
        """The robots' ids, in the order given."""
        return tuple(self._robots)

    async def _each(self, act: Callable[[Robot], Awaitable[Any]]) -> dict[str, Any]:
        results = await asyncio.gather(*(act(r) for r in self._robots.values()),
                                       return_exceptions=True)
        for res in results:  # an error of ours (not a robot's refusal) is raised
            if isinstance(res, BaseException) and not isinstance(res, VirgortError):
                raise res
        return dict(zip(self._robots, results, strict=True))

    async def estop(self, *, timeout: float | None = None) -> dict[str, Any]:
        """E-stop every robot at once (each retried on `busy`, see `Robot.estop`).

        Returns
        -------
        dict
            By robot id: None, or the `VirgortError` (`NoReply`, `RemoteError`) it gave.
        """
        return await self._each(lambda r: r.estop(timeout=timeout))

    async def stop(self, *, timeout: float | None = None) -> dict[str, Any]:
        """Pause every robot at once; by robot id: None or its error (as `estop`)."""
        return await self._each(lambda r: r.stop(timeout=timeout))

    async def status(self, *, timeout: float | None = None) -> dict[str, Any]:
        """Every robot's status; by robot id: a `RuntimeStatus` or its error."""
        return await self._each(lambda r: r.status(timeout=timeout))

    async def _merged(self, name: str, rel: str, queue: int,
                      decode: Callable[[bytes], Any]) -> AsyncIterator[tuple[str, Any]]:
        if self._closed:
            raise ClientClosed("fleet connection closed")
        stats = bridge.StreamStats()
        feed = bridge.Feed(queue, stats)
        sub = bridge.subscribe(self._session, f"{ROOT}/*/{rel}", feed.push)
        self._feeds.add(feed)
        try:
            while not self._closed:
                key, raw = await feed.get()
                rid = robot_of(key)
                if rid not in self._robots:
                    continue
                try:
                    item = decode(raw)
                except (TransportError, ProtocolError):
                    stats.undecodable += 1
                    continue
                if item is not None:
                    yield rid, item
        except ClientClosed:
            return
        finally:
            self._feeds.discard(feed)
            bridge.undeclare(sub)

    def poses(self, *, queue: int = 64) -> AsyncIterator[tuple[str, Pose]]:
        """(robot id, pose) from every robot of the fleet, as published (one subscriber).

        Yields
        ------
        tuple of (str, Pose)
            The robot and its pose.
        """
        return self._merged("pose", STATE_POSE, queue, pose_record)

    def statuses(self, *, queue: int = 64) -> AsyncIterator[tuple[str, RuntimeStatus]]:
        """(robot id, status) from every robot's status publications (one subscriber).

        Yields
        ------
        tuple of (str, RuntimeStatus)
            The robot and its status.
        """
        return self._merged("status", RUNTIME_STATUS, queue,
                            status_record)

    def events(self, *, queue: int = 256) -> AsyncIterator[tuple[str, RuntimeEvent]]:
        """(robot id, event) from every robot's event stream (one subscriber).

        Yields
        ------
        tuple of (str, RuntimeEvent)
            The robot and the event.
        """
        return self._merged("events", RUNTIME_EVENTS, queue,
                            event_record)
