"""A TCP fault proxy for tests: put it between a process and a Zenoh router on loopback
and make the link bad while they run (delay and jitter, a bandwidth limit, a black hole,
reset connections), switchable at run time from the test's thread.

The proxy runs its own asyncio loop on a daemon thread; every setter is thread-safe.
Each connection is two byte streams ("up": client -> target, "down": target -> client),
each pumped in order: a chunk read at time a is written at max(a + delay + jitter,
the previous chunk's release, when the bandwidth limit lets it through), so jitter
delays the stream but never reorders it (Zenoh runs over TCP; a reordered or a
truncated stream would be a corrupt one, not a bad network).

Black hole: the connections stay open and nothing passes either way. The proxy keeps
reading and *holds* the bytes (as a radio link's retransmit queue does): when the hole
lifts, what was held flows on in order, unless an end closed meanwhile (Zenoh drops a
link whose lease expired) -- a close is part of the stream and is delivered in its
place. A connection accepted during the hole is held the same way. To model a link
that loses what it held, call `reset()`: every connection is closed with an RST and
its held bytes are discarded.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import random
import socket
import struct
import threading
import time
from collections.abc import Iterator
from typing import Literal

Direction = Literal["up", "down", "both"]
CHUNK = 4096


@dataclasses.dataclass(frozen=True)
class LinkFaults:
    """One direction's faults: a delay (s) with a uniform jitter of +-`jitter_s`, and a
    bandwidth limit (bytes/s; None: none)."""

    delay_s: float = 0.0
    jitter_s: float = 0.0
    rate_bps: float | None = None

    def __post_init__(self) -> None:
        if self.delay_s < 0 or self.jitter_s < 0 or self.jitter_s > self.delay_s:
            raise ValueError(f"need 0 <= jitter_s <= delay_s, got {self}")
        if self.rate_bps is not None and self.rate_bps <= 0:
            raise ValueError(f"rate_bps must be > 0, got {self.rate_bps}")


@dataclasses.dataclass
class ProxyStats:
    accepted: int = 0
    open: int = 0
    resets: int = 0
    bytes_up: int = 0
    bytes_down: int = 0


class _Pipe:
    """One direction of one connection: read, stamp, release in order."""

    def __init__(self, proxy: FaultProxy, direction: Literal["up", "down"],
                 reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.proxy, self.direction = proxy, direction
        self.reader, self.writer = reader, writer
        self.queue: asyncio.Queue[tuple[float, bytes]] = asyncio.Queue()
        self.last_release = 0.0
        self.link_free = 0.0

    async def read(self) -> None:
        while True:
            try:
                data = await self.reader.read(CHUNK)
            except (ConnectionError, OSError):
                data = b""
            self.queue.put_nowait((self._release_at(len(data)), data))
            if not data:
                return

    def _release_at(self, n: int) -> float:
        f = self.proxy.faults(self.direction)
        now = time.monotonic()
        jitter = self.proxy.rng.uniform(-f.jitter_s, f.jitter_s) if f.jitter_s else 0.0
        at = max(now + f.delay_s + jitter, self.last_release)  # never overtake the one before
        if f.rate_bps is not None:
            at = max(at, self.link_free)
            self.link_free = at + n / f.rate_bps
        self.last_release = at
        return at

    async def write(self) -> None:
        while True:
            at, data = await self.queue.get()
            delay = at - time.monotonic()
            if delay > 0:
                await asyncio.sleep(delay)
            await self.proxy._passing[self.direction].wait()  # a black hole holds here
            if not data:
                with contextlib.suppress(OSError):
                    self.writer.write_eof()
                return
            if self.direction == "up":
                self.proxy.stats.bytes_up += len(data)
            else:
                self.proxy.stats.bytes_down += len(data)
            self.writer.write(data)
            try:
                await self.writer.drain()
            except (ConnectionError, OSError):
                return


class FaultProxy:
    """`with FaultProxy(target_port) as px:` listens on 127.0.0.1:`px.port` and forwards
    to 127.0.0.1:`target_port`; `px.set(...)`, `px.black_hole(...)`, `px.reset()` from
    any thread."""

    def __init__(self, target_port: int, port: int = 0, seed: int = 1) -> None:
        self.target_port = target_port
        self.port = port
        self.stats = ProxyStats()
        self.rng = random.Random(seed)  # the jitter's own stream: no global state
        self._lock = threading.Lock()
        self._faults = {"up": LinkFaults(), "down": LinkFaults()}
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, daemon=True,
                                        name="faultproxy")
        self._conns: set[asyncio.Task[None]] = set()
        self._pumps: set[asyncio.Task[None]] = set()
        self._writers: set[asyncio.StreamWriter] = set()
        self._server: asyncio.Server | None = None
        self._passing = {"up": asyncio.Event(), "down": asyncio.Event()}

    @property
    def endpoint(self) -> str:
        return f"tcp/127.0.0.1:{self.port}"

    # -- lifetime ---------------------------------------------------------------

    def __enter__(self) -> FaultProxy:
        self._thread.start()
        self._call(self._start())
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if not self._thread.is_alive():
            return
        self._call(self._stop())
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(5)
        self._loop.close()

    async def _start(self) -> None:
        for ev in self._passing.values():
            ev.set()
        self._server = await asyncio.start_server(self._serve, "127.0.0.1", self.port)
        self.port = self._server.sockets[0].getsockname()[1]

    async def _stop(self) -> None:
        if self._server is not None:
            self._server.close()
        await self._reset()
        if self._server is not None:
            await self._server.wait_closed()

    def _call(self, coro: object) -> object:
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(10)  # type: ignore[arg-type]

    # -- the switches (any thread) -------------------------------------------------

    def set(self, direction: Direction = "both", *, delay_s: float = 0.0,
            jitter_s: float = 0.0, rate_bps: float | None = None) -> None:
        """Faults from now on for chunks read from now on (what is queued keeps its
        release time, and order is kept either way)."""
        f = LinkFaults(delay_s, jitter_s, rate_bps)
        with self._lock:
            for d in ("up", "down") if direction == "both" else (direction,):
                self._faults[d] = f

    def clear(self) -> None:
        """No delay, no limit, no black hole."""
        self.set()
        self.black_hole(False)

    def faults(self, direction: Literal["up", "down"]) -> LinkFaults:
        with self._lock:
            return self._faults[direction]

    def black_hole(self, on: bool = True, direction: Direction = "both") -> None:
        """Stop (True) or let pass (False) every byte going `direction`, connections
        kept open."""
        for d in ("up", "down") if direction == "both" else (direction,):
            ev = self._passing[d]
            self._loop.call_soon_threadsafe(ev.clear if on else ev.set)

    def reset(self) -> None:
        """Close every connection now with an RST; held and queued bytes are lost.
        Returns when they are closed (new connections are accepted at once)."""
        self._call(self._reset())

    # -- the loop's side ---------------------------------------------------------------

    async def _reset(self) -> None:
        for w in list(self._writers):
            sock = w.get_extra_info("socket")
            if sock is not None:  # linger 0: close() sends an RST, not a FIN
                with contextlib.suppress(OSError):
                    sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER,
                                    struct.pack("ii", 1, 0))
            w.transport.abort()
        # The pumps are cancelled, not the connections' tasks (asyncio's server would
        # log a cancelled handler as an error): each then closes its connection.
        for t in list(self._pumps):
            t.cancel()
        conns = list(self._conns)
        await asyncio.wait(conns, timeout=5) if conns else None
        self.stats.resets += 1

    async def _serve(self, c_reader: asyncio.StreamReader,
                     c_writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        assert task is not None
        self._conns.add(task)
        self._writers.add(c_writer)
        self.stats.accepted += 1
        self.stats.open += 1
        t_writer: asyncio.StreamWriter | None = None
        try:
            t_reader, t_writer = await asyncio.open_connection("127.0.0.1", self.target_port)
            self._writers.add(t_writer)
            up = _Pipe(self, "up", c_reader, t_writer)
            down = _Pipe(self, "down", t_reader, c_writer)
            pumps = [asyncio.create_task(x) for x in
                     (up.read(), up.write(), down.read(), down.write())]
            self._pumps.update(pumps)
            try:
                # Done when both writers have delivered their end (or an end broke).
                await asyncio.wait([pumps[1], pumps[3]])  # a cancelled pump too
            finally:
                for p in pumps:
                    p.cancel()
                await asyncio.gather(*pumps, return_exceptions=True)
                self._pumps.difference_update(pumps)
        except (ConnectionError, OSError):
            pass  # the target is not there (a router being restarted): close the client
        finally:
            for w in (c_writer, t_writer):
                if w is not None:
                    self._writers.discard(w)
                    w.close()
            self._conns.discard(task)
            self.stats.open -= 1


@contextlib.contextmanager
def fault_proxy(target_port: int, port: int = 0) -> Iterator[FaultProxy]:
    """A running `FaultProxy`, closed at the end."""
    with FaultProxy(target_port, port) as px:
        yield px
