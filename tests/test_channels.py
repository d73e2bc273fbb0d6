"""Typed channels: stamping, sequence numbers, drops, ages and closed-end errors."""

from __future__ import annotations

import asyncio

import pytest

from virgort.errors import ChannelClosed, PeerGone
from virgort.runtime.channels import Fifo, Latest


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t


def test_latest_stamps_and_counts_overwrites() -> None:
    """A latest-value channel keeps the newest item, numbers them, counts unread overwrites."""
    c = FakeClock()
    ch: Latest[int] = Latest("x", c)
    assert ch.get() is None and ch.age() == float("inf")
    ch.send(1)
    c.t = 0.5
    ch.send(2)
    item = ch.get()
    assert item is not None and (item.value, item.seq, item.t) == (2, 2, 0.5)
    c.t = 0.8
    assert ch.age() == pytest.approx(0.3)
    st = ch.statistics()
    assert (st.sent, st.received, st.dropped) == (2, 1, 1)


def test_latest_fresh_respects_max_age() -> None:
    """`fresh` hands out an item only while it is younger than the limit."""
    c = FakeClock()
    ch: Latest[str] = Latest("x", c)
    ch.send("a")
    c.t = 0.09
    assert ch.fresh(0.1) is not None
    c.t = 0.11
    assert ch.fresh(0.1) is None


def test_latest_source_time_stamp() -> None:
    """A sender may stamp with the time the source measured the value."""
    ch: Latest[int] = Latest("x", FakeClock())
    assert ch.send(5, t=-1.0).t == -1.0


def test_latest_closed_send_raises_and_waiter_sees_peer_gone() -> None:
    """Sending on a closed channel is ChannelClosed; a waiting reader gets PeerGone."""

    async def main() -> None:
        ch: Latest[int] = Latest("x", FakeClock())
        waiter = asyncio.create_task(ch.wait_newer(0))
        await asyncio.sleep(0)
        ch.close()
        with pytest.raises(PeerGone):
            await waiter
        with pytest.raises(ChannelClosed):
            ch.send(1)

    asyncio.run(main())


def test_latest_wait_newer_wakes_on_send() -> None:
    """A reader waiting for a newer item wakes when one is sent."""

    async def main() -> None:
        ch: Latest[int] = Latest("x", FakeClock())
        ch.send(1)
        waiter = asyncio.create_task(ch.wait_newer(1))
        await asyncio.sleep(0)
        assert not waiter.done()
        ch.send(7)
        item = await waiter
        assert (item.value, item.seq) == (7, 2)

    asyncio.run(main())


def test_fifo_bounded_drops_and_counts() -> None:
    """A full FIFO refuses (and counts) new items instead of blocking the sender."""
    ch: Fifo[int] = Fifo("q", FakeClock(), maxsize=2)
    assert ch.send_nowait(1) and ch.send_nowait(2)
    assert not ch.send_nowait(3)
    assert [i.value for i in ch.drain()] == [1, 2]
    st = ch.statistics()
    assert (st.sent, st.received, st.dropped) == (3, 2, 1)


def test_fifo_closed_ends() -> None:
    """Closed send side → ChannelClosed for the sender, PeerGone for an empty reader;
    closed receive side → PeerGone for the sender."""

    async def main() -> None:
        ch: Fifo[int] = Fifo("q", FakeClock())
        ch.send_nowait(1)
        ch.close_send()
        with pytest.raises(ChannelClosed):
            ch.send_nowait(2)
        assert (await ch.receive()).value == 1
        with pytest.raises(PeerGone):
            await ch.receive()
        other: Fifo[int] = Fifo("r", FakeClock())
        other.close_receive()
        with pytest.raises(PeerGone):
            other.send_nowait(1)

    asyncio.run(main())


def test_fifo_rejects_zero_size() -> None:
    """A FIFO must hold at least one item."""
    with pytest.raises(ValueError, match="maxsize"):
        Fifo("q", FakeClock(), maxsize=0)


def test_post_threadsafe_is_seen_by_readers_without_waking() -> None:
    """A value posted from another thread becomes the newest item at the next read,
    stamped at its arrival on the real clock; only the newest of several is kept."""
    import threading

    from virgort.runtime.clock import MonotonicClock

    clock = MonotonicClock()
    ch: Latest[int] = Latest("pose", clock)
    t0 = clock.now()
    th = threading.Thread(target=lambda: [ch.post_threadsafe(i) for i in range(5)])
    th.start()
    th.join()
    item = ch.get()
    assert item is not None and item.value == 4 and item.seq == 1
    assert t0 <= item.t <= clock.now()
    assert ch.get() is item  # nothing new since
