"""The peer of the runtime's loop timing: bare asyncio loops, nothing else.

`python -m bench.bare_loop --duration S [--connect EP --robot ID]` runs four periodic
tasks at the runtime's default rates on absolute `time.monotonic()` deadlines, on the
same loop type (`run_real`: uvloop when installed), with the same skip-missed-cycles
rule as `Runtime._periodic` and an empty body. With `--connect`, a fifth, event-driven
task takes `sensor/mag` from Zenoh exactly as the runtime's plant adapter does
(decode on Zenoh's thread, `call_soon_threadsafe` into the loop) and records the
inter-arrival error the runtime's sensing task records. Prints one JSON object.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import sys
import time

import numpy as np

from virgort.config import VirgoConfig, ZenohConfig
from virgort.runtime.clock import run_real


def summarize(late_s: list[float], period: float, overruns: int) -> dict[str, float | int]:
    """The same figures as `LoopSummary` (signed lateness, ms), plus the earliest wake
    and the p99 of |lateness|: uvloop's millisecond timers can wake a task early."""
    if not late_s:
        return {"cycles": 0, "overruns": overruns, "late_p50_ms": math.nan,
                "late_p99_ms": math.nan, "late_max_ms": math.nan}
    a = np.asarray(late_s) * 1e3
    p50, p99 = np.percentile(a, [50, 99])
    return {"cycles": len(late_s), "overruns": overruns, "late_p50_ms": float(p50),
            "late_p99_ms": float(p99), "late_max_ms": float(a.max()),
            "late_min_ms": float(a.min()), "abs_p99_ms": float(np.percentile(abs(a), 99)),
            "rate_hz": 1.0 / period}


def grid_jitter(t: list[float], period: float) -> dict[str, float | int]:
    """Deviation of wake-up times from their own best-fit absolute grid, ms.

    Phase-free, so it needs only the wake times (a runtime's WheelCommand stamps, or
    ours): the grid's phase is the circular mean of the residuals modulo the period;
    deviations beyond half a period wrap, so gaps over 1.5 periods are counted apart."""
    if len(t) < 10:
        return {"cycles": len(t), "dev_p50_ms": math.nan, "dev_p99_ms": math.nan,
                "dev_max_ms": math.nan, "skips": 0}
    a = np.sort(np.asarray(t))
    r = np.mod(a - a[0], period)
    phase = np.angle(np.mean(np.exp(2j * np.pi * r / period))) * period / (2 * np.pi)
    dev = np.abs(np.mod(a - a[0] - phase + period / 2, period) - period / 2) * 1e3
    p50, p99 = np.percentile(dev, [50, 99])
    return {"cycles": len(a), "dev_p50_ms": float(p50), "dev_p99_ms": float(p99),
            "dev_max_ms": float(dev.max()), "skips": int(np.sum(np.diff(a) > 1.5 * period))}


async def periodic(period: float, until: float, out: list[float],
                   wakes: list[float]) -> int:
    """Absolute deadlines, late cycles skip missed ones (as the runtime does)."""
    overruns = 0
    next_t = time.monotonic()
    while True:
        next_t += period
        delay = next_t - time.monotonic()
        await asyncio.sleep(delay if delay > 0 else 0)
        now = time.monotonic()
        if now >= until:
            return overruns
        late = now - next_t
        if late > period:
            next_t += math.floor(late / period) * period
        w0 = time.perf_counter()
        out.append(late)
        wakes.append(now)
        if late + (time.perf_counter() - w0) > period:
            overruns += 1


async def mag_events(zc: ZenohConfig, robot: str, period: float, until: float,
                     out: list[float]) -> None:
    """Inter-arrival error of sensor/mag, handed into the loop like ZenohPlant does."""
    from virgort.transport import codec
    from virgort.transport.keys import RobotKeys
    from virgort.transport.session import open_session

    loop = asyncio.get_running_loop()
    q: asyncio.Queue[float] = asyncio.Queue()

    def on_sample(sample: object) -> None:
        codec.decode_mag(sample.payload.to_bytes())  # type: ignore[attr-defined]
        loop.call_soon_threadsafe(q.put_nowait, 0.0)

    session = open_session(zc)
    try:
        sub = session.declare_subscriber(RobotKeys(robot).mag, on_sample)
        last: float | None = None
        while time.monotonic() < until:
            try:
                async with asyncio.timeout(max(0.01, until - time.monotonic())):
                    await q.get()
            except TimeoutError:
                break
            now = time.monotonic()
            if last is not None:
                out.append(max(0.0, (now - last) - period))
            last = now
        sub.undeclare()
    finally:
        session.close()


async def main(args: argparse.Namespace) -> dict:
    rates = VirgoConfig().rates
    hz = {"sensing": rates.sensing_hz, "commander": rates.commander_hz,
          "controller": rates.controller_hz, "drivetrain": rates.drivetrain_hz}
    until = time.monotonic() + args.duration
    lates: dict[str, list[float]] = {k: [] for k in hz}
    wakes: dict[str, list[float]] = {k: [] for k in hz}
    cpu: dict[str, float] = {}

    async def cpu_window() -> None:
        # The CPU floor of the same wake-ups with no control work, measured after a
        # 1 s settle (imports and the session's start are not part of it).
        await asyncio.sleep(1.0)
        cpu["t0"], cpu["c0"] = time.monotonic(), time.process_time()
        await asyncio.sleep(max(0.0, until - time.monotonic() - 0.05))
        cpu["share"] = (time.process_time() - cpu["c0"]) / (time.monotonic() - cpu["t0"])

    async with asyncio.TaskGroup() as tg:
        tg.create_task(cpu_window())
        tasks = {k: tg.create_task(periodic(1.0 / f, until, lates[k], wakes[k]))
                 for k, f in hz.items()}
        mag: list[float] = []
        if args.connect:
            zc = ZenohConfig(listen=("tcp/127.0.0.1:0",), connect=(args.connect,),
                             multicast_scouting=False)
            tg.create_task(mag_events(zc, args.robot, 1.0 / rates.sensing_hz, until, mag))
    out: dict = {k: summarize(lates[k], 1.0 / hz[k], tasks[k].result()) for k in hz}
    out["drivetrain_grid"] = grid_jitter(wakes["drivetrain"], 1.0 / hz["drivetrain"])
    if args.connect:
        out["sensing_events"] = summarize(mag, 1.0 / rates.sensing_hz, 0)
    out["loop"] = type(asyncio.get_running_loop()).__module__
    out["cpu_share"] = cpu.get("share")
    return out


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, required=True)
    p.add_argument("--connect", default=None)
    p.add_argument("--robot", default="r1")
    result = run_real(main(p.parse_args()))
    sys.stdout.write(json.dumps(result) + "\n")
