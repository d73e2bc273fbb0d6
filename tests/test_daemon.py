"""`virgort.daemon.serve`, the one way every daemon runs (issue 11, M2): each way out (a
real signal, the stop event, a duration, a part that ends or fails, a cancellation from
outside) runs `on_stop` to its end before the parts are cancelled or the error raised."""

from __future__ import annotations

import asyncio
import os
import signal

import pytest

from virgort.daemon import STOP_SIGNALS, serve
from virgort.errors import TransportError


class Log:
    """What happened, in order."""

    def __init__(self) -> None:
        self.events: list[str] = []

    async def forever(self, name: str) -> None:
        self.events.append(f"{name} started")
        try:
            await asyncio.Event().wait()
        except asyncio.CancelledError:
            self.events.append(f"{name} cancelled")
            raise

    async def on_stop(self) -> None:
        self.events.append("on_stop begins")
        await asyncio.sleep(0)  # an awaiting on_stop (the bridge's zero wheels)
        self.events.append("on_stop done")


def test_the_signal_set_is_every_catchable_terminating_one() -> None:
    names = {s.name for s in STOP_SIGNALS}
    assert {"SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT", "SIGUSR1", "SIGUSR2", "SIGALRM",
            "SIGXCPU", "SIGXFSZ"} <= names
    assert "SIGPIPE" not in names and "SIGKILL" not in names


def test_a_real_signal_runs_on_stop_then_cancels_the_parts() -> None:
    log = Log()

    async def main() -> None:
        async def kill_soon() -> None:
            await asyncio.sleep(0.05)
            os.kill(os.getpid(), signal.SIGUSR1)
            await asyncio.Event().wait()

        await asyncio.wait_for(
            serve({"a": log.forever("a"), "killer": kill_soon()}, name="t",
                  on_stop=log.on_stop, signals=(signal.SIGUSR1,)), 10)

    asyncio.run(main())
    assert log.events == ["a started", "on_stop begins", "on_stop done", "a cancelled"]


def test_the_stop_event_and_the_duration_end_it() -> None:
    log = Log()

    async def by_event() -> None:
        stop = asyncio.Event()
        asyncio.get_running_loop().call_later(0.05, stop.set)
        await asyncio.wait_for(serve({"a": log.forever("a")}, name="t", stop=stop,
                                     on_stop=log.on_stop, signals=()), 10)

    asyncio.run(by_event())
    assert log.events[-1] == "a cancelled" and "on_stop done" in log.events

    log = Log()

    async def by_duration() -> None:
        await asyncio.wait_for(serve({"a": log.forever("a")}, name="t", duration_s=0.05,
                                     on_stop=log.on_stop, signals=()), 10)

    asyncio.run(by_duration())
    assert log.events == ["a started", "on_stop begins", "on_stop done", "a cancelled"]


def test_a_failing_part_runs_on_stop_and_raises_its_own_error() -> None:
    """Not an ExceptionGroup: the CLI prints a VirgortError in one line."""
    log = Log()

    async def fails() -> None:
        await asyncio.sleep(0.01)
        raise TransportError("link gone")

    async def main() -> None:
        await asyncio.wait_for(serve({"a": log.forever("a"), "b": fails()}, name="t",
                                     on_stop=log.on_stop, signals=()), 10)

    with pytest.raises(TransportError, match="link gone"):
        asyncio.run(main())
    assert log.events[-2:] == ["on_stop begins", "on_stop done"], log.events
    assert "a cancelled" in log.events


def test_a_part_that_returns_ends_the_daemon() -> None:
    log = Log()

    async def short() -> None:
        await asyncio.sleep(0.01)

    async def main() -> None:
        await asyncio.wait_for(serve({"a": log.forever("a"), "b": short()}, name="t",
                                     on_stop=log.on_stop, signals=()), 10)

    asyncio.run(main())
    assert log.events == ["a started", "on_stop begins", "on_stop done", "a cancelled"]


def test_graceful_waits_for_the_parts_that_on_stop_ends() -> None:
    """`virgort run`: the stop shuts the runtime down; its part ends after braking."""
    done: list[str] = []

    async def main() -> None:
        stop = asyncio.Event()
        shutdown = asyncio.Event()

        async def runtime() -> None:
            await shutdown.wait()
            await asyncio.sleep(0.02)  # braking to a standstill
            done.append("braked")

        asyncio.get_running_loop().call_later(0.05, stop.set)
        await asyncio.wait_for(serve({"rt": runtime()}, name="t", stop=stop,
                                     on_stop=shutdown.set, graceful=True, signals=()), 10)

    asyncio.run(main())
    assert done == ["braked"]


def test_cancelled_from_outside_still_runs_on_stop() -> None:
    log = Log()

    async def main() -> None:
        task = asyncio.create_task(serve({"a": log.forever("a")}, name="t",
                                         on_stop=log.on_stop, signals=()))
        await asyncio.sleep(0.02)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task

    asyncio.run(main())
    assert "on_stop done" in log.events and "a cancelled" in log.events


def test_parts_are_named_after_the_daemon() -> None:
    names: list[str] = []

    async def me() -> None:
        task = asyncio.current_task()
        assert task is not None
        names.append(task.get_name())

    asyncio.run(serve({"world": me()}, name="sim", signals=()))
    assert names == ["sim:world"]


def test_the_part_error_keeps_its_own_cause() -> None:
    """The bridge raises `TransportError(...) from exc`: the cause survives the unwrap."""
    async def fails() -> None:
        try:
            raise OSError("pty closed")  # noqa: TRY301 - the test makes a chained error
        except OSError as exc:
            raise TransportError("bridge failed: pty closed") from exc

    with pytest.raises(TransportError) as info:
        asyncio.run(serve({"bridge": fails()}, name="t", signals=()))
    assert isinstance(info.value.__cause__, OSError)
