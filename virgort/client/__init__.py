"""`virgort.client`: an asyncio API for scripts that drive VIRGO robots.

::

    async with virgort.client.connect("r1", connect="tcp/127.0.0.1:7447") as robot:
        mission = await robot.goto(0.8, 0.0)
        async for pose in robot.poses():
            if pose.x > 0.4:
                break                       # the pose subscriber is undeclared
        result = await robot.wait(mission, timeout=60)
        await robot.estop()

Actions are coroutines (one per command verb), telemetry streams are async generators,
and `Robot.wait` is resolved by the runtime's own events for that mission. No thread is
visible: Zenoh's callbacks reach the loop through `call_soon_threadsafe` only. Importing
this package loads neither numpy nor the simulator, the runtime or the config model.
See docs/client.md.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Generator, Iterable, Sequence
from types import TracebackType
from typing import TYPE_CHECKING, Any, Generic, TypeVar

import zenoh

from virgort.client.bridge import StreamStats, open_session, zenoh_config
from virgort.client.errors import (
    BadRequest,
    Busy,
    ClientClosed,
    ClientError,
    Estopped,
    Held,
    InternalError,
    NoReply,
    ProtocolError,
    RemoteError,
    RuntimeRestarted,
    UnknownVerb,
    WaitTimeout,
)
from virgort.client.fleet import Fleet
from virgort.client.robot import Robot
from virgort.client.streams import AVOIDANCE, MISSION, SAFETY, Telemetry
from virgort.client.types import Ending, MissionResult, PlantLink, UnknownEvent

if TYPE_CHECKING:
    from virgort.client.wire import RuntimeEvent, event_type


def __getattr__(name: str) -> Any:
    # The runtime's record types load with the first decoded sample, not at import.
    if name in ("RuntimeEvent", "event_type"):
        from virgort.client import wire

        return getattr(wire, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "AVOIDANCE",
    "MISSION",
    "SAFETY",
    "BadRequest",
    "Busy",
    "ClientClosed",
    "ClientError",
    "Connection",
    "Ending",
    "Estopped",
    "Fleet",
    "Held",
    "InternalError",
    "MissionResult",
    "NoReply",
    "PlantLink",
    "ProtocolError",
    "RemoteError",
    "Robot",
    "RuntimeEvent",
    "RuntimeRestarted",
    "StreamStats",
    "Telemetry",
    "UnknownEvent",
    "UnknownVerb",
    "WaitTimeout",
    "connect",
    "connect_fleet",
    "event_type",
    "open_session",
    "zenoh_config",
]

C = TypeVar("C", Robot, Fleet)


class Connection(Generic[C]):
    """What `connect` and `connect_fleet` return: use it as ``async with ... as robot``
    (closed on the way out), or ``robot = await ...`` and close it with `aclose`.

    Parameters
    ----------
    make : callable
        Builds the `Robot` or `Fleet` on an open session.
    session : zenoh.Session, optional
        A session to use (left open at the end); None: one is opened and closed here.
    config, connect
        As for `open_session`, when no `session` is given.
    """

    def __init__(self, make: Callable[[zenoh.Session], C], *,
                 session: zenoh.Session | None, config: Any,
                 connect: str | Sequence[str] | None) -> None:
        self._make: Callable[[zenoh.Session], C] = make
        self._session = session
        self._owns = session is None
        self._config = config
        self._connect = connect
        self.target: C | None = None

    async def open(self) -> C:
        """Open the session (unless given) and start the robot or fleet."""
        if self._session is None:
            self._session = await open_session(self._config, self._connect)
        target = self._make(self._session)
        try:
            await target.start()
        except BaseException:
            await self._close_session()
            raise
        self.target = target
        return target

    async def aclose(self) -> None:
        """Close the robot or fleet, then the session if it was opened here."""
        if self.target is not None:
            await self.target.close()
        await self._close_session()

    async def _close_session(self) -> None:
        if self._owns and self._session is not None:
            session, self._session = self._session, None
            await asyncio.to_thread(session.close)

    def __await__(self) -> Generator[Any, None, C]:
        return self.open().__await__()

    async def __aenter__(self) -> C:
        return await self.open()

    async def __aexit__(self, exc_type: type[BaseException] | None,
                        exc: BaseException | None, tb: TracebackType | None) -> None:
        await self.aclose()


def connect(robot: str, *, zenoh_config: Any = None, connect: str | Sequence[str] | None = None,
            session: zenoh.Session | None = None,
            reply_timeout: float = 3.0) -> Connection[Robot]:
    """Connect to one robot's runtime.

    Parameters
    ----------
    robot : str
        The robot's id.
    zenoh_config : zenoh.Config, str, os.PathLike or ZenohConfig, optional
        How to open the session (a Zenoh config, a JSON5 file, or virgort's
        `ZenohConfig`); default: a loopback peer.
    connect : str or sequence of str, optional
        Endpoints to connect to (default ``tcp/127.0.0.1:7447``, virgort's discovery
        endpoint, when there is no `zenoh_config`).
    session : zenoh.Session, optional
        Use this open session instead (it is left open).
    reply_timeout : float
        Default time to wait for a command's reply, s.

    Returns
    -------
    Connection
        ``async with connect(...) as robot:`` gives a `Robot`.
    """
    return Connection(lambda s: Robot(s, robot, reply_timeout=reply_timeout),
                      session=session, config=zenoh_config, connect=connect)


def connect_fleet(robots: Iterable[str], *, zenoh_config: Any = None,
                  connect: str | Sequence[str] | None = None,
                  session: zenoh.Session | None = None,
                  reply_timeout: float = 3.0) -> Connection[Fleet]:
    """Connect to several robots over one session.

    Parameters
    ----------
    robots : iterable of str
        The robots' ids.
    zenoh_config, connect, session, reply_timeout
        As for `connect`.

    Returns
    -------
    Connection
        ``async with connect_fleet(...) as fleet:`` gives a `Fleet`.
    """
    ids = list(robots)
    return Connection(lambda s: Fleet(s, ids, reply_timeout=reply_timeout),
                      session=session, config=zenoh_config, connect=connect)

