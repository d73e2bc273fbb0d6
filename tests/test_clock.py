"""Clocks: the virtual-time loop jumps over idle time, deterministically."""

from __future__ import annotations

import asyncio
import threading
import time

from virgort.runtime.clock import LoopClock, MonotonicClock, run_real, run_virtual


def _ticker_trace() -> list[tuple[str, float]]:
    clock = LoopClock()
    trace: list[tuple[str, float]] = []

    async def tick(name: str, rate: float, n: int) -> None:
        t = clock.now()
        for _ in range(n):
            t += 1.0 / rate
            await clock.sleep_until(t)
            trace.append((name, round(clock.now(), 9)))

    async def main() -> None:
        await asyncio.gather(tick("a", 80, 80 * 30), tick("b", 10, 300), tick("c", 50, 1500))

    run_virtual(main())
    return trace


def test_virtual_clock_runs_30s_of_loops_fast_and_on_time() -> None:
    """30 virtual seconds of three periodic loops take far less wall time, wake exactly
    on their deadlines, and end at t = 30 s."""
    w0 = time.perf_counter()
    trace = _ticker_trace()
    wall = time.perf_counter() - w0
    assert wall < 10.0  # generous sanity bound: ~0.05 s here
    assert len(trace) == 80 * 30 + 300 + 1500
    b = [t for n, t in trace if n == "b"]
    assert b[0] == 0.1 and abs(b[-1] - 30.0) < 1e-6


def test_virtual_clock_is_deterministic() -> None:
    """Two runs of the same tasks interleave identically."""
    assert _ticker_trace() == _ticker_trace()


def test_virtual_loop_wakes_for_threadsafe_calls() -> None:
    """A thread can still wake a virtual loop that has nothing scheduled."""

    async def main() -> str:
        loop = asyncio.get_running_loop()
        fut: asyncio.Future[str] = loop.create_future()
        threading.Timer(0.05, lambda: loop.call_soon_threadsafe(fut.set_result, "hi")).start()
        return await fut

    assert run_virtual(main()) == "hi"


def test_monotonic_clock_sleeps_real_time() -> None:
    """The real clock's sleep_until returns at or after the deadline."""
    clock = MonotonicClock()

    async def main() -> float:
        deadline = clock.now() + 0.02
        await clock.sleep_until(deadline)
        return clock.now() - deadline

    assert run_real(main()) >= 0.0


def test_run_real_runs_on_uvloop_and_says_so_when_it_cannot() -> None:
    """uvloop is a dependency: the daemons' loop is uvloop's; where it cannot be
    imported they run on asyncio's default loop and log a warning saying so."""
    import subprocess
    import sys

    probe = ("import asyncio, logging, sys\n"
             "logging.basicConfig(level=logging.WARNING)\n"
             "{block}"
             "from virgort.runtime.clock import run_real\n"
             "async def main():\n"
             "    return type(asyncio.get_running_loop()).__module__\n"
             "print(run_real(main()))\n")
    with_uv = subprocess.run([sys.executable, "-c", probe.format(block="")],
                             capture_output=True, text=True, timeout=60, check=True)
    assert with_uv.stdout.strip().startswith("uvloop"), with_uv.stdout
    assert "uvloop is not installed" not in with_uv.stderr
    without = subprocess.run(
        [sys.executable, "-c", probe.format(block="sys.modules['uvloop'] = None\n")],
        capture_output=True, text=True, timeout=60, check=True)
    assert without.stdout.strip().startswith("asyncio"), without.stdout
    assert "uvloop is not installed" in without.stderr, without.stderr
