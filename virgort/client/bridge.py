"""Zenoh into asyncio: sessions, queries that never block the loop, and subscriptions
handed over through `call_soon_threadsafe` only.

Zenoh calls its callbacks on its own threads (directly: `indirect=False`, no extra Python
thread per primitive); each callback does the least it can — take the payload's bytes and
schedule the rest on the loop — and never blocks. Decoding, bookkeeping and waking the
waiting coroutine all happen on the loop.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import zenoh

from virgort.client.errors import ClientClosed, ClientError

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"  # virgort's default discovery endpoint
# An empty answer that came back at once is asked again after RETRY_FIRST_S, then after
# twice as long each time up to RETRY_EMPTY_S.
RETRY_FIRST_S = 0.002
RETRY_EMPTY_S = 0.05

OnRaw = Callable[[str, bytes], None]


# --------------------------------------------------------------------------- sessions


def zenoh_config(config: Any = None, connect: str | Sequence[str] | None = None) -> zenoh.Config:
    """The `zenoh.Config` for a client session.

    Parameters
    ----------
    config : zenoh.Config, str, os.PathLike or None
        A Zenoh config, or the path of a JSON5 config file; None: a peer that listens on
        an ephemeral loopback port.
    connect : str or sequence of str, optional
        Endpoints to connect to (they replace the config's); with neither `config` nor
        `connect`, virgort's default discovery endpoint ``tcp/127.0.0.1:7447``.

    Returns
    -------
    zenoh.Config
        With multicast scouting off, as every virgort session (it would leave loopback).

    Raises
    ------
    ClientError
        If the file cannot be read or a value is refused.
    """
    try:
        if isinstance(config, zenoh.Config):
            conf = config
        elif config is not None:
            conf = zenoh.Config.from_file(os.fspath(config))
        else:
            conf = zenoh.Config()
            conf.insert_json5("listen/endpoints", json.dumps(["tcp/127.0.0.1:0"]))
        endpoints = [connect] if isinstance(connect, str) else list(connect or ())
        if endpoints or config is None:
            conf.insert_json5("connect/endpoints", json.dumps(endpoints or [DEFAULT_ENDPOINT]))
        conf.insert_json5("scouting/multicast/enabled", "false")
    except Exception as exc:  # zenoh raises its own ZError (and ValueError on bad JSON)
        raise ClientError(f"zenoh config refused: {exc}") from exc
    return conf


async def open_session(config: Any = None,
                       connect: str | Sequence[str] | None = None) -> zenoh.Session:
    """Open a Zenoh session without blocking the loop.

    Parameters
    ----------
    config : zenoh.Config, str, os.PathLike, virgort ZenohConfig or None
        As for `zenoh_config`; a `virgort.config.ZenohConfig` (what `virgort` commands
        build from their flags) is opened as `virgort.transport.session` opens it.
    connect : str or sequence of str, optional
        Endpoints to connect to.

    Returns
    -------
    zenoh.Session
        The open session; the caller closes it.
    """
    if hasattr(config, "model_fields") and connect is None:  # a virgort ZenohConfig
        from virgort.transport.session import open_session as open_virgort

        return await asyncio.to_thread(open_virgort, config)
    conf = zenoh_config(config, connect)
    try:
        return await asyncio.to_thread(zenoh.open, conf)
    except Exception as exc:
        raise ClientError(f"cannot open zenoh session: {exc}") from exc


# --------------------------------------------------------------------------- queries


def _handing(loop: asyncio.AbstractEventLoop, fn: Callable[..., None]) -> Callable[..., None]:
    """`fn` called on `loop` from any thread; nothing if the loop has closed."""
    def hand(*args: Any) -> None:
        with contextlib.suppress(RuntimeError):  # the loop is closed: nobody waits
            loop.call_soon_threadsafe(fn, *args)
    return hand


async def query(session: zenoh.Session, key: str, payload: bytes | None, timeout: float,
                *, every: bool = False) -> list[tuple[str, bytes]]:
    """Send one query; its replies as (key, payload) pairs (error replies included).

    The loop keeps running while Zenoh waits: the reply callbacks hand each reply over
    with `call_soon_threadsafe`. Cancelling the coroutine cancels the query.

    Parameters
    ----------
    session : zenoh.Session
        The session to ask on.
    key : str
        The selector.
    payload : bytes or None
        The query's payload.
    timeout : float
        Zenoh's query timeout, s.
    every : bool
        False: return at the first reply (a command to one robot). True: every queryable
        that matches, each reply kept, until the query ends (a fleet command).

    Returns
    -------
    list of (str, bytes)
        The replies (empty: nobody answered).
    """
    loop = asyncio.get_running_loop()
    done: asyncio.Future[None] = loop.create_future()
    got: list[tuple[str, bytes]] = []

    def on_reply(key_expr: str, data: bytes) -> None:
        got.append((key_expr, data))
        if not every and not done.done():
            done.set_result(None)

    def on_end() -> None:
        if not done.done():
            done.set_result(None)

    reply_in, end_in = _handing(loop, on_reply), _handing(loop, on_end)

    def callback(reply: zenoh.Reply) -> None:  # Zenoh's thread
        sample = reply.ok
        if sample is not None:
            reply_in(str(sample.key_expr), sample.payload.to_bytes())
        elif reply.err is not None:
            reply_in(key, reply.err.payload.to_bytes())

    token = zenoh.CancellationToken()
    options: dict[str, Any] = {}
    if every:
        options = {"target": zenoh.QueryTarget.ALL,
                   "consolidation": zenoh.ConsolidationMode.NONE}
    try:
        session.get(key, zenoh.handlers.Callback(callback, end_in, indirect=False),
                    payload=payload, timeout=timeout, cancellation_token=token, **options)
    except zenoh.ZError as exc:
        raise ClientError(f"query {key} failed: {exc}") from exc
    try:
        # Zenoh ends every query by its timeout; the guard is for a drop that never comes.
        async with asyncio.timeout(timeout + 1.0):
            await done
    except TimeoutError:
        token.cancel()
    except asyncio.CancelledError:
        token.cancel()
        raise
    return got


async def ask(session: zenoh.Session, key: str, payload: bytes | None,
              timeout: float) -> bytes | None:
    """The first reply to a query, or None if none came within `timeout` s.

    An empty answer that comes back at once means the query reached no one: on a
    session opened moments ago the routes are still forming, so it is asked again
    (after 2 ms, then twice as long each time up to 50 ms: routes usually form within a
    few ms, and `virgort cmd`, which opens its session just before, should not wait
    longer) until `timeout`. An empty answer after a full wait is not asked again (the
    query may have been delivered).
    """
    deadline = time.monotonic() + timeout
    pause = RETRY_FIRST_S
    while True:
        asked = time.monotonic()
        left = deadline - asked
        got = await query(session, key, payload, max(RETRY_EMPTY_S, left))
        if got:
            return got[0][1]
        now = time.monotonic()
        if now - asked >= 0.5 * left or now + pause >= deadline:
            return None
        await asyncio.sleep(pause)
        pause = min(RETRY_EMPTY_S, 2 * pause)


# --------------------------------------------------------------------------- subscriptions


def subscribe(session: zenoh.Session, key: str, on_raw: OnRaw) -> zenoh.Subscriber[None]:
    """Declare a subscriber whose samples reach `on_raw(key, payload)` on the running loop.

    Parameters
    ----------
    session : zenoh.Session
        The session.
    key : str
        The key expression (wildcards allowed).
    on_raw : callable
        Called on the loop with each sample's key and payload bytes.

    Returns
    -------
    zenoh.Subscriber
        Undeclare it to stop (`undeclare`).
    """
    hand = _handing(asyncio.get_running_loop(), on_raw)

    def callback(sample: zenoh.Sample) -> None:  # Zenoh's thread: bytes, and hand over
        hand(str(sample.key_expr), sample.payload.to_bytes())

    try:
        return session.declare_subscriber(key, zenoh.handlers.Callback(callback,
                                                                        indirect=False))
    except zenoh.ZError as exc:
        raise ClientError(f"cannot subscribe to {key}: {exc}") from exc


def watch_liveliness(session: zenoh.Session, key: str,
                     on_change: Callable[[str, bool], None]) -> zenoh.Subscriber[None]:
    """Liveliness tokens under `key`: `on_change(token key, alive)` on the running loop,
    for those already there (history) and for each one that comes or goes.

    Returns
    -------
    zenoh.Subscriber
        Undeclare it to stop.
    """
    hand = _handing(asyncio.get_running_loop(), on_change)

    def callback(sample: zenoh.Sample) -> None:  # Zenoh's thread
        hand(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

    try:
        return session.liveliness().declare_subscriber(
            key, zenoh.handlers.Callback(callback, indirect=False), history=True)
    except zenoh.ZError as exc:
        raise ClientError(f"cannot watch liveliness of {key}: {exc}") from exc


def undeclare(entity: Any) -> None:
    """Undeclare a subscriber (or any Zenoh entity); quiet if it is gone already."""
    with contextlib.suppress(zenoh.ZError):
        entity.undeclare()


@dataclass(slots=True)
class StreamStats:
    """What one kind of stream has seen, over every stream of that kind.

    Attributes
    ----------
    received : int
        Samples handed in.
    dropped : int
        Samples replaced by newer ones before they were read (a full queue).
    undecodable : int
        Samples that were not the documented wire form (skipped).
    open : int
        Streams of this kind open now (each one a Zenoh subscriber).
    """

    received: int = 0
    dropped: int = 0
    undecodable: int = 0
    open: int = 0

    def as_dict(self) -> dict[str, int]:
        """The counters by name."""
        return asdict(self)


class Feed:
    """Raw samples waiting on the loop: a FIFO of `size` that drops its oldest (size 1:
    the latest value). Loop-only; `push` is what a subscription's samples reach."""

    def __init__(self, size: int, stats: StreamStats) -> None:
        if size < 1:
            raise ValueError(f"queue size must be ≥ 1, got {size}")
        self._items: deque[tuple[str, bytes]] = deque()
        self._size = size
        self._stats = stats
        self._waiter: asyncio.Future[None] | None = None
        self.closed = False

    def push(self, key: str, raw: bytes) -> None:
        """Queue one sample (on the loop); the oldest goes if the queue is full."""
        if self.closed:
            return
        self._stats.received += 1
        if len(self._items) >= self._size:
            self._items.popleft()
            self._stats.dropped += 1
        self._items.append((key, raw))
        self._wake()

    def _wake(self) -> None:
        if self._waiter is not None and not self._waiter.done():
            self._waiter.set_result(None)

    def close(self) -> None:
        """No more samples: a reader waiting in `get` is woken and told so."""
        self.closed = True
        self._wake()

    async def get(self) -> tuple[str, bytes]:
        """The oldest sample waiting; raises `ClientClosed` once closed."""
        while not self._items:
            if self.closed:
                raise ClientClosed("the stream's connection was closed")
            self._waiter = asyncio.get_running_loop().create_future()
            try:
                await self._waiter
            finally:
                self._waiter = None
        return self._items.popleft()
