"""Typed channels between tasks: latest-value for state, bounded FIFO for events.

Every message is stamped with the sender's clock time and a per-channel sequence
number. Tasks never block each other: a latest-value channel overwrites, and a full
FIFO drops (and counts) rather than making the sender wait. Errors follow trio:
`ChannelClosed` when your own end is closed, `PeerGone` when the other end is.
"""

from __future__ import annotations

import asyncio
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Generic, TypeVar

from virgort.errors import ChannelClosed, PeerGone
from virgort.runtime.clock import Clock, MonotonicClock

T = TypeVar("T")


@dataclass(frozen=True, slots=True)
class Stamped(Generic[T]):
    """A value with the time it was sent and its sequence number on its channel."""

    value: T
    t: float
    seq: int


@dataclass(frozen=True, slots=True)
class ChannelStats:
    name: str
    sent: int
    received: int
    dropped: int
    closed: bool


class Latest(Generic[T]):
    """A latest-value channel: one writer side, any number of readers, never blocks.

    A reader sees the newest value, its age on the channel's clock, and can wait for
    one newer than the last it saw.
    """

    def __init__(self, name: str, clock: Clock):
        self.name = name
        self._clock = clock
        self._item: Stamped[T] | None = None
        self._seq = 0
        self._reads = 0
        self._overwritten = 0
        self._unread = False
        self._closed = False
        self._changed = asyncio.Event()
        # Values posted from another thread wait here (deque append/popleft are atomic)
        # until a reader on the loop takes them: no loop wake-up per value.
        self._inbox: deque[tuple[T, float | None]] = deque(maxlen=1)
        self._stamp_in_thread = isinstance(clock, MonotonicClock)
        self._tap: Callable[[T], None] | None = None

    def tap(self, fn: Callable[[T], None] | None) -> None:
        """Hand every value given to this channel to `fn` as well (a recorder; None: no
        more), as it is given: in `send`, on the loop, and in `post_threadsafe`, in the
        poster's thread, whether a reader takes the value or not. `fn` must be quick and
        must not raise; without a tap the channel costs what it did."""
        self._tap = fn

    def post_threadsafe(self, value: T) -> None:
        """From any thread: make `value` the newest item without waking the event loop.

        For state that readers poll (pose, plant status): readers see it at their next
        read. The stamp is the arrival time when the channel runs on the real monotonic
        clock (else the time a reader takes it). Waiters in `wait_newer` are not woken:
        use `loop.call_soon_threadsafe(channel.send, value)` for event-driven readers.
        """
        if self._tap is not None:
            self._tap(value)
        self._inbox.append((value, time.monotonic() if self._stamp_in_thread else None))

    def _pull(self) -> None:
        try:
            value, t = self._inbox.popleft()
        except IndexError:
            return
        self._put(value, t)  # (tapped when it was posted)

    def send(self, value: T, *, t: float | None = None) -> Stamped[T]:
        """Publish `value` (stamped now, or at `t` when the source measured it)."""
        if self._tap is not None:
            self._tap(value)
        return self._put(value, t)

    def _put(self, value: T, t: float | None) -> Stamped[T]:
        if self._closed:
            raise ChannelClosed(f"channel {self.name!r} is closed")
        if self._unread:
            self._overwritten += 1
        self._seq += 1
        item = Stamped(value, self._clock.now() if t is None else t, self._seq)
        self._item = item
        self._unread = True
        self._changed.set()
        return item

    def get(self) -> Stamped[T] | None:
        """The newest item, or None if nothing was ever sent."""
        if self._inbox:
            self._pull()
        if self._item is not None and self._unread:
            self._unread = False
            self._reads += 1
        return self._item

    def peek(self) -> Stamped[T] | None:
        """The newest item without marking it read."""
        if self._inbox:
            self._pull()
        return self._item

    def age(self) -> float:
        """Seconds since the newest item's stamp; infinite if nothing was sent."""
        if self._inbox:
            self._pull()
        if self._item is None:
            return float("inf")
        return self._clock.now() - self._item.t

    def fresh(self, max_age: float) -> Stamped[T] | None:
        """The newest item if it is no older than `max_age`, else None."""
        item = self.get()
        if item is None or self._clock.now() - item.t > max_age:
            return None
        return item

    async def wait_newer(self, seq: int) -> Stamped[T]:
        """Wait for an item with a sequence number above `seq`."""
        while True:
            item = self._item
            if item is not None and item.seq > seq:
                self._unread = False
                self._reads += 1
                return item
            if self._closed:
                raise PeerGone(f"channel {self.name!r}: the sender closed it")
            self._changed.clear()
            await self._changed.wait()

    def close(self) -> None:
        self._closed = True
        self._changed.set()

    @property
    def closed(self) -> bool:
        return self._closed

    def statistics(self) -> ChannelStats:
        return ChannelStats(self.name, self._seq, self._reads, self._overwritten, self._closed)


class Fifo(Generic[T]):
    """A bounded FIFO for events and commands. A full queue drops the newest item
    (and counts it) instead of blocking the sender."""

    def __init__(self, name: str, clock: Clock, maxsize: int = 64):
        if maxsize < 1:
            raise ValueError("maxsize must be at least 1")
        self.name = name
        self._clock = clock
        self._q: deque[Stamped[T]] = deque()
        self._maxsize = maxsize
        self._seq = 0
        self._received = 0
        self._dropped = 0
        self._send_closed = False
        self._recv_closed = False
        self._nonempty = asyncio.Event()

    def send_nowait(self, value: T, *, t: float | None = None) -> bool:
        """Queue `value`; False (and counted) if the queue was full."""
        if self._send_closed:
            raise ChannelClosed(f"channel {self.name!r}: send side is closed")
        if self._recv_closed:
            raise PeerGone(f"channel {self.name!r}: the receiver is gone")
        self._seq += 1
        if len(self._q) >= self._maxsize:
            self._dropped += 1
            return False
        self._q.append(Stamped(value, self._clock.now() if t is None else t, self._seq))
        self._nonempty.set()
        return True

    def receive_nowait(self) -> Stamped[T] | None:
        if self._recv_closed:
            raise ChannelClosed(f"channel {self.name!r}: receive side is closed")
        if not self._q:
            return None
        self._received += 1
        return self._q.popleft()

    def drain(self) -> list[Stamped[T]]:
        """Everything queued, oldest first."""
        items = []
        while (item := self.receive_nowait()) is not None:
            items.append(item)
        return items

    async def receive(self) -> Stamped[T]:
        while True:
            item = self.receive_nowait()
            if item is not None:
                return item
            if self._send_closed:
                raise PeerGone(f"channel {self.name!r}: the sender closed it")
            self._nonempty.clear()
            await self._nonempty.wait()

    def close_send(self) -> None:
        self._send_closed = True
        self._nonempty.set()

    def close_receive(self) -> None:
        self._recv_closed = True
        self._q.clear()

    def __len__(self) -> int:
        return len(self._q)

    def statistics(self) -> ChannelStats:
        return ChannelStats(
            self.name, self._seq, self._received, self._dropped,
            self._send_closed or self._recv_closed,
        )
