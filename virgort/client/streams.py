"""`Telemetry`: one robot's published streams — pose, magnetometer samples, runtime
status, events, detections — each an async generator with its own Zenoh subscriber,
undeclared when the generator closes (a ``break`` out of ``async for``, or
`contextlib.aclosing`). Subscriptions only: an identity that may read but not command
(a `viewer` under the shipped access control) can use every one. `Robot` adds the
commands and `wait` on top.
"""

from __future__ import annotations

from collections.abc import AsyncIterator, Callable, Iterable
from typing import TYPE_CHECKING, TypeVar

import zenoh

from virgort.client import bridge
from virgort.client.errors import ClientClosed, ProtocolError
from virgort.errors import TransportError
from virgort.transport.keys import RobotKeys

if TYPE_CHECKING:  # (loaded at the first sample decoded: `import virgort.client` is light)
    from virgort.client.wire import RuntimeEvent
    from virgort.messages import MagSample, Pose
    from virgort.runtime import journal as jr
    from virgort.runtime.status import RuntimeStatus

T = TypeVar("T")

# Event types by wire name (`virgort.runtime.journal.EventType`; tests check they match).
AVOIDANCE = frozenset({"transition", "detection", "right_of_way"})
MISSION = frozenset({"mission", "mission_reached", "mission_failed", "waypoint_reached"})
SAFETY = frozenset({"estop", "stop", "resume", "reset", "safe_stop", "recovered",
                    "plant_link"})


def status_record(raw: bytes) -> RuntimeStatus:
    """A status publication's payload as the runtime's `RuntimeStatus`."""
    from virgort.client import wire
    from virgort.transport import codec

    return wire.status_of(codec.decode_record(raw))


def event_record(raw: bytes) -> RuntimeEvent:
    """An event publication's payload as the runtime's record of it."""
    from virgort.client import wire
    from virgort.transport import codec

    return wire.event_of(codec.decode_event(raw))


def pose_record(raw: bytes) -> Pose:
    """A pose publication's payload as a `Pose`."""
    from virgort.transport import codec

    return codec.decode_pose(raw)


def mag_record(raw: bytes) -> MagSample:
    """A magnetometer sample's payload as a `MagSample`."""
    from virgort.transport import codec

    return codec.decode_mag(raw)


class Telemetry:
    """One robot's published streams, over a Zenoh session.

    Parameters
    ----------
    session : zenoh.Session
        An open session (not closed here).
    robot_id : str
        The robot's id (``[A-Za-z0-9_-]``, 1–32 characters).
    """

    def __init__(self, session: zenoh.Session, robot_id: str) -> None:
        self.keys = RobotKeys(robot_id)
        self.robot_id = robot_id
        self._session = session
        self._stats: dict[str, bridge.StreamStats] = {}
        self._feeds: set[bridge.Feed] = set()
        self._closed = False

    @property
    def session(self) -> zenoh.Session:
        """The Zenoh session this robot is reached over (for a script's own keys)."""
        return self._session

    def _end_streams(self) -> None:
        self._closed = True
        for feed in list(self._feeds):
            feed.close()

    # ------------------------------------------------------------------ streams

    def statistics(self) -> dict[str, dict[str, int]]:
        """Per stream kind (``pose``, ``status``, ...): received, dropped, undecodable,
        open."""
        return {k: s.as_dict() for k, s in self._stats.items()}

    async def _stream(self, name: str, key: str, queue: int,
                      decode: Callable[[str, bytes], T | None]) -> AsyncIterator[T]:
        """Each decoded sample of `key` (None from `decode`: skipped), through a feed of
        `queue`; the subscriber lives as long as the generator."""
        if self._closed:
            raise ClientClosed(f"{self.robot_id}: connection closed")
        stats = self._stats.setdefault(name, bridge.StreamStats())
        feed = bridge.Feed(queue, stats)
        sub = bridge.subscribe(self._session, key, feed.push)
        self._feeds.add(feed)
        stats.open += 1
        try:
            while True:
                try:
                    k, raw = await feed.get()
                except ClientClosed:
                    return
                try:
                    item = decode(k, raw)
                except (TransportError, ProtocolError):
                    stats.undecodable += 1
                    continue
                if item is not None:
                    yield item
        finally:
            stats.open -= 1
            self._feeds.discard(feed)
            bridge.undeclare(sub)

    def poses(self, *, queue: int = 1) -> AsyncIterator[Pose]:
        """The robot's pose as the plant publishes it (latest value by default: a slow
        reader gets the newest, the rest are counted as dropped).

        Parameters
        ----------
        queue : int
            Samples kept for a slow reader (1: the latest only).

        Yields
        ------
        Pose
            World frame, m and rad (`virgort.messages.Pose`).
        """
        return self._stream("pose", self.keys.pose, queue, lambda _k, raw: pose_record(raw))

    def mag(self, *, queue: int = 1) -> AsyncIterator[MagSample]:
        """Magnetometer samples as the plant publishes them (body frame, T).

        Yields
        ------
        MagSample
            `virgort.messages.MagSample`.
        """
        return self._stream("mag", self.keys.mag, queue, lambda _k, raw: mag_record(raw))

    def statuses(self, *, queue: int = 1) -> AsyncIterator[RuntimeStatus]:
        """The runtime's status publications (``commands.status_hz``, 5 Hz by default):
        subscriptions only, so a read-only identity may use it.

        Yields
        ------
        RuntimeStatus
            The runtime's own status record.
        """
        return self._stream("status", self.keys.runtime_status, queue,
                            lambda _k, raw: status_record(raw))

    def events(self, types: Iterable[str] | None = None, *,
               queue: int = 256) -> AsyncIterator[RuntimeEvent]:
        """The runtime's events as it publishes them, oldest first.

        Parameters
        ----------
        types : iterable of str, optional
            Only these wire types (e.g. `AVOIDANCE`, `MISSION`, `SAFETY`, or names such
            as ``"estop"``); default every event.
        queue : int
            Events kept for a slow reader; beyond it the oldest are dropped (counted).

        Yields
        ------
        RuntimeEvent
            A `virgort.runtime.journal` record, a `DetectionRecord`, a `PlantLink` or an
            `UnknownEvent`.
        """
        wanted = None if types is None else frozenset(types)

        def decode(_k: str, raw: bytes) -> RuntimeEvent | None:
            from virgort.client.wire import event_type

            ev = event_record(raw)
            return ev if wanted is None or event_type(ev) in wanted else None

        return self._stream("events", self.keys.events, queue, decode)

    def detections(self, *, queue: int = 256) -> AsyncIterator[jr.DetectionRecord]:
        """Each obstacle the runtime's detector flags (a rising flag), as logged.

        Yields
        ------
        DetectionRecord
            Approach angle (rad), |ΔB| (T), distance (m) and the pose then.
        """
        def decode(_k: str, raw: bytes) -> jr.DetectionRecord | None:
            from virgort.runtime import journal as jr

            ev = event_record(raw)
            return ev if isinstance(ev, jr.DetectionRecord) else None

        return self._stream("detections", self.keys.events, queue, decode)
