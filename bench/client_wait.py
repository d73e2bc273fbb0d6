"""`Robot.wait` latency: `virgort sim` + `virgort run` on loopback, missions to where the
robot stands (each reached in a few commander cycles), and for each one the time from
its `mission_reached` event reaching this process to `wait` returning, against the 2 ms
p99 goal.

Both ends are stamped in this process on its monotonic clock: a plain Zenoh callback on
the same event key (on the client's own session, declared before the client's subscribers)
notes when the event arrived, and the script notes when `await robot.wait(mission)`
returned. The floor beside it is the bare
hand-over from that callback into the loop (`call_soon_threadsafe`, then the loop runs
it), measured on the same events.

`python -m bench.client_wait [--missions N]` prints the figures as JSON.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import sys
import time
from typing import Any

import zenoh

import virgort.client as vc
from bench.procs import BenchError, Fleet
from virgort.transport import codec
from virgort.transport.keys import RobotKeys

GOAL_P99_S = 0.002


def _pct(xs: list[float]) -> dict[str, float]:
    if not xs:
        return {"n": 0, "p50_ms": math.nan, "p99_ms": math.nan, "max_ms": math.nan}
    a = sorted(x * 1e3 for x in xs)

    def q(p: float) -> float:
        k = (len(a) - 1) * p
        lo, hi = math.floor(k), math.ceil(k)
        return a[lo] + (a[hi] - a[lo]) * (k - lo)

    return {"n": len(a), "p50_ms": q(0.50), "p99_ms": q(0.99), "max_ms": a[-1]}


async def _measure(hub: str, robot: str, missions: int) -> dict[str, Any]:
    loop = asyncio.get_running_loop()
    arrived: dict[int, float] = {}
    hop: dict[int, float] = {}  # the bare hand-over: when the loop ran it

    def on_loop(mission: int, t_arrival: float) -> None:
        hop[mission] = time.monotonic() - t_arrival

    def on_event(sample: zenoh.Sample) -> None:  # Zenoh's thread
        t = time.monotonic()
        ev = codec.decode_event(sample.payload.to_bytes())
        if ev.get("type") == "mission_reached":
            arrived[ev["mission"]] = t
            loop.call_soon_threadsafe(on_loop, ev["mission"], t)

    lags: list[float] = []
    held = 0
    session = await vc.open_session(connect=hub)
    # Declared before the client's own subscribers on the same session (Zenoh calls a
    # sample's subscribers in the order they were declared, on one thread).
    sub = session.declare_subscriber(RobotKeys(robot).events, on_event)
    async with vc.connect(robot, session=session, reply_timeout=15.0) as r:
        try:
            deadline = time.monotonic() + 30
            while True:
                st = await r.status()
                if st.hold is None and st.pose is not None:
                    break
                if time.monotonic() > deadline:
                    raise BenchError(f"{robot} never ready: hold {st.hold}")
                await asyncio.sleep(0.1)
            await asyncio.sleep(0.3)  # the subscribers reach the runtime
            while len(lags) < missions:
                if held > missions:
                    raise BenchError(f"{robot} held {held} times")
                pose = (await r.status()).pose
                assert pose is not None
                try:
                    mission = await r.goto(pose.x, pose.y)
                except vc.Held:  # a load spike on a shared machine: not what is timed
                    held += 1
                    await asyncio.sleep(0.2)
                    continue
                result = await r.wait(mission, timeout=30)
                returned = time.monotonic()
                if not result.reached:
                    raise BenchError(f"mission {mission}: {result}")
                t0 = time.monotonic()
                while mission not in arrived:  # (our own callback may run a moment later)
                    if time.monotonic() - t0 > 2:
                        raise BenchError(f"mission {mission}: its event never came")
                    await asyncio.sleep(0.0005)
                lags.append(returned - arrived[mission])
        finally:
            sub.undeclare()
    await asyncio.to_thread(session.close)
    return {"lags_s": lags, "hop_s": [hop[m] for m in sorted(hop)], "held": held}


def measure(missions: int, robot: str = "r1") -> dict[str, Any]:
    with Fleet() as fleet:
        fleet.sim([robot]).wait_for("serving", 30)
        fleet.runtime(robot, "--set", "safety.sensor_max_age_s=0.3",
                      "--set", "safety.pose_max_age_s=0.3",
                      "--set", "safety.wheels_max_age_s=0.3",
                      "--set", "safety.link_max_age_s=0.3").wait_for("up", 30)
        return asyncio.run(_measure(fleet.hub, robot, missions))


def summary(m: dict[str, Any]) -> dict[str, Any]:
    return {"missions": len(m["lags_s"]), "event_to_wait": _pct(m["lags_s"]),
            "bare_hand_over": _pct(m["hop_s"]), "goal_p99_ms": GOAL_P99_S * 1e3,
            "held_retries": m["held"]}


def run(quick: bool) -> dict[str, Any]:
    return summary(measure(20 if quick else 200))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.client_wait")
    p.add_argument("--missions", type=int, default=200, help="missions to time")
    args = p.parse_args(argv)
    if args.missions < 1:
        sys.stderr.write("python -m bench.client_wait: error: --missions: ≥ 1 expected\n")
        return 2
    sys.stdout.write(json.dumps(summary(measure(args.missions)), indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
