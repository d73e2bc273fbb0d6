"""How the runtime's tasks are paced: on absolute deadlines on the clock's grid, or by
the arrival of a channel's samples. Each calls a synchronous step and times it."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TypeVar

from virgort.runtime.channels import Latest
from virgort.runtime.clock import Clock
from virgort.runtime.stats import LoopStats

T = TypeVar("T")


async def periodic(clock: Clock, stats: LoopStats, body: Callable[[float], None]) -> None:
    """Run `body(now)` on absolute deadlines; a late cycle skips missed ones, never bursts."""
    period = stats.period
    # Deadlines on the clock's own grid (multiples of the period), so the tasks of
    # several robots in one process wake in the same loop iteration, not one by one.
    next_t = math.floor(clock.now() / period) * period
    while True:
        next_t += period
        await clock.sleep_until(next_t)
        now = clock.now()
        late = now - next_t
        if late > period:
            next_t += math.floor(late / period) * period
        w0 = time.perf_counter()
        body(now)
        stats.record(late, time.perf_counter() - w0)


async def paced(clock: Clock, stats: LoopStats, channel: Latest[T],
                body: Callable[[float, T], None]) -> None:
    """Run `body(now, value)` for each new value on `channel` (paced by its source).
    The value's age is watched elsewhere (the controller's tick), not by a timeout
    here: a timer armed and cancelled per sample cost ~5 % of a run."""
    last_seq = 0
    last_t: float | None = None
    while True:
        item = await channel.wait_newer(last_seq)
        w0 = time.perf_counter()
        now = clock.now()
        if last_t is not None:
            stats.record(max(0.0, (now - last_t) - stats.period), 0.0)
        last_t = now
        last_seq = item.seq
        body(now, item.value)
        stats.record_exec(time.perf_counter() - w0)
