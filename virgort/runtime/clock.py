"""Injected time: the real monotonic clock, and a virtual clock for fast, deterministic runs.

Tasks only ever call `clock.now()` and `await clock.sleep_until(t)`. On the virtual
clock the event loop itself runs on virtual time: when every task is waiting, the loop
jumps straight to the next deadline instead of sleeping, so a 60 s scenario finishes
as fast as the CPU allows and always in the same order.
"""

from __future__ import annotations

import asyncio
import logging
import selectors
import time
from collections.abc import Coroutine
from typing import Any, Protocol, TypeVar

log = logging.getLogger("virgort.runtime")

T = TypeVar("T")


class Clock(Protocol):
    """What a task may know of time."""

    def now(self) -> float:
        """Seconds on a monotonic scale (origin arbitrary)."""
        ...

    async def sleep_until(self, deadline: float) -> None:
        """Return at or after `deadline` (on this clock)."""
        ...

    async def sleep(self, seconds: float) -> None: ...


class MonotonicClock:
    """Real time: `time.monotonic()`, which stays fine-grained under uvloop too."""

    def now(self) -> float:
        return time.monotonic()

    async def sleep_until(self, deadline: float) -> None:
        delay = deadline - time.monotonic()
        # asyncio.sleep(0) still yields, so a late task never starves the others.
        await asyncio.sleep(delay if delay > 0 else 0)

    async def sleep(self, seconds: float) -> None:
        await asyncio.sleep(max(0.0, seconds))


class LoopClock:
    """Time of the running event loop; on a `VirtualTimeLoop` this is virtual time."""

    def __init__(self) -> None:
        self._loop: asyncio.AbstractEventLoop | None = None

    def now(self) -> float:
        loop = self._loop
        if loop is None or loop.is_closed():
            loop = self._loop = asyncio.get_running_loop()
        return loop.time()

    async def sleep_until(self, deadline: float) -> None:
        delay = deadline - self.now()
        await asyncio.sleep(delay if delay > 0 else 0)

    async def sleep(self, seconds: float) -> None:
        await asyncio.sleep(max(0.0, seconds))


class _VirtualSelector(selectors.BaseSelector):
    """A selector whose waits cost no wall time: a timeout advances the virtual clock.

    Real file descriptors (the loop's self-pipe for `call_soon_threadsafe`) are still
    polled without blocking, so threads can wake the loop.
    """

    def __init__(self, loop: VirtualTimeLoop):
        self._real = selectors.DefaultSelector()
        self._loop = loop
        self._n = 0

    def register(self, fileobj: Any, events: int, data: Any = None) -> selectors.SelectorKey:
        return self._real.register(fileobj, events, data)

    def unregister(self, fileobj: Any) -> selectors.SelectorKey:
        return self._real.unregister(fileobj)

    def modify(self, fileobj: Any, events: int, data: Any = None) -> selectors.SelectorKey:
        return self._real.modify(fileobj, events, data)

    # Polling the real descriptors costs a system call; doing it on every loop
    # iteration would dominate a fast simulation, so poll every few iterations (a
    # thread's wake-up then waits at most that many iterations; virtual runs are meant
    # to be single-threaded anyway, and their order does not depend on this).
    POLL_EVERY = 16

    def select(self, timeout: float | None = None) -> list[tuple[selectors.SelectorKey, int]]:
        if timeout is None:
            # Nothing scheduled in virtual time: only another thread can wake us.
            return self._real.select(None)
        self._n += 1
        if self._n >= self.POLL_EVERY:
            self._n = 0
            ready = self._real.select(0)
            if ready:
                return ready
        if timeout > 0:
            self._loop._virtual_now += timeout
        return []

    def close(self) -> None:
        self._real.close()

    def get_map(self) -> Any:
        return self._real.get_map()


class VirtualTimeLoop(asyncio.SelectorEventLoop):
    """An event loop whose `time()` is virtual and jumps to the next timer when idle."""

    def __init__(self, start: float = 0.0):
        self._virtual_now = float(start)
        super().__init__(selector=_VirtualSelector(self))
        self._clock_resolution = 1e-9

    def time(self) -> float:
        return self._virtual_now


def run_virtual(main: Coroutine[Any, Any, T], *, start: float = 0.0) -> T:
    """Run `main` to completion on a fresh `VirtualTimeLoop` (like `asyncio.run`)."""
    with asyncio.Runner(loop_factory=lambda: VirtualTimeLoop(start)) as runner:
        return runner.run(main)


def run_real(main: Coroutine[Any, Any, T], *, use_uvloop: bool = True) -> T:
    """Run `main` on the real clock, with uvloop when it is installed and wanted."""
    factory = None
    if use_uvloop:
        try:
            import uvloop

            factory = uvloop.new_event_loop
        except ImportError:  # a dependency, but a platform may lack it: say so, run on
            log.warning("uvloop is not installed: running on asyncio's default loop, "
                        "which is less punctual and costs more CPU (docs/performance.md)")
    with asyncio.Runner(loop_factory=factory) as runner:
        return runner.run(main)
