"""One way to run a daemon: its parts as the tasks of one TaskGroup, until a stop.

`virgort sim`, `run`, `bridge` and `router` all run through `serve`. A stop is any of
`STOP_SIGNALS`, the daemon's own `stop` event set by someone else, a `duration_s` that
has passed, or a part that ends (returns or raises). On every one of those paths
`on_stop` runs exactly to its end once (it is what leaves the wheels at zero), and only
then are the parts that still run cancelled, or, with `graceful=True`, waited for: their
`on_stop` ends them (a runtime brakes to a standstill before its `run()` returns).

Under systemd (`NOTIFY_SOCKET` set) `serve` also speaks the notify protocol
(`virgort.notify`): STATUS and READY from the daemon's `state`, WATCHDOG pings while
`alive` holds, STOPPING=1 as soon as a stop begins.
"""

from __future__ import annotations

import asyncio
import inspect
import signal
from collections.abc import Awaitable, Callable, Coroutine, Iterable, Mapping
from typing import Any

from virgort import notify

# Every signal whose default action ends a daemon and that can be caught: each one
# brakes the wheels to zero and exits 0, as SIGINT does. (SIGHUP: the terminal or ssh
# session closed; SIGQUIT: Ctrl-\; SIGUSR*/SIGALRM/SIGXCPU/SIGXFSZ/SIGPWR: a stray kill,
# a timer, a systemd CPU or file limit, a UPS. SIGKILL cannot be caught: the plant's
# watchdog stops the robot then. SIGPIPE stays ignored, as Python sets it.)
STOP_SIGNALS: tuple[signal.Signals, ...] = tuple(
    getattr(signal, name) for name in (
        "SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT", "SIGUSR1", "SIGUSR2", "SIGALRM",
        "SIGXCPU", "SIGXFSZ", "SIGPWR")
    if hasattr(signal, name))

OnStop = Callable[[], Awaitable[None] | None]


class _Once:
    """`on_stop`, run to its end at most once (again if it was cut short)."""

    def __init__(self, on_stop: OnStop | None) -> None:
        self._on_stop = on_stop
        self.finished = False

    async def __call__(self) -> None:
        if self.finished or self._on_stop is None:
            self.finished = True
            return
        result = self._on_stop()
        if inspect.isawaitable(result):
            await result
        self.finished = True


def install_stop_signals(stop: asyncio.Event,
                         signals: Iterable[signal.Signals] = STOP_SIGNALS) -> None:
    """Make each of `signals` set `stop` in the running loop (instead of its default)."""
    loop = asyncio.get_running_loop()
    for sig in signals:
        loop.add_signal_handler(sig, stop.set)


async def serve(
    parts: Mapping[str, Coroutine[Any, Any, object]],
    *,
    name: str,
    stop: asyncio.Event | None = None,
    on_stop: OnStop | None = None,
    graceful: bool = False,
    duration_s: float | None = None,
    signals: Iterable[signal.Signals] = STOP_SIGNALS,
    state: notify.StateFn | None = None,
    alive: Callable[[], bool] | None = None,
) -> None:
    """Run each of `parts` as a task named `<name>:<part>` in one TaskGroup until a stop.

    `stop` (made here when None) is the daemon's stop event: `signals` set it, and a
    part may look at it. A part's exception is raised as itself when it is the only one
    (so the CLI prints one line), else as the TaskGroup's ExceptionGroup; `on_stop` has
    run to its end before either is raised.

    `state()` says whether the daemon is ready and what it waits for (default: ready,
    "serving"); `alive()` whether its work still advances (default: the loop runs).
    """
    stop = asyncio.Event() if stop is None else stop
    install_stop_signals(stop, signals)
    finish = _Once(on_stop)
    tasks: list[asyncio.Task[object]] = []
    notifier = notify.Notifier()
    said_stopping = False

    def stopping() -> None:
        nonlocal said_stopping
        if not said_stopping:
            said_stopping = True
            notify.stopping(notifier, f"{name}: stopping")

    async def part(coro: Coroutine[Any, Any, object]) -> object:
        try:
            return await coro
        finally:
            stop.set()  # a part that ends ends the daemon

    async def watch() -> None:
        try:
            await asyncio.wait_for(stop.wait(), duration_s)
        except TimeoutError:
            stop.set()
        stopping()
        await finish()
        if not graceful:
            for t in tasks:
                t.cancel()

    try:
        async with asyncio.TaskGroup() as tg:
            for key, coro in parts.items():
                tasks.append(tg.create_task(part(coro), name=f"{name}:{key}"))
            tg.create_task(watch(), name=f"{name}:stop")
            tg.create_task(notify.supervise(
                notifier, stop, state or (lambda: (True, f"{name}: serving")), alive,
                notify.watchdog_period()), name=f"{name}:notify")
    except BaseExceptionGroup as group:
        stopping()
        await finish()  # a part failed: the wheels still end stopped
        errors = group.exceptions
        if len(errors) == 1 and isinstance(errors[0], Exception):
            raise errors[0]  # noqa: B904  (its own __cause__ is kept)
        raise
    finally:
        if not finish.finished:
            stopping()
            await finish()  # cancelled from outside, or a watcher cut short
        notifier.close()
