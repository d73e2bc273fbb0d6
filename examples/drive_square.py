"""Drive a square: one `waypoints` mission through four corners back to the start, its
progress printed from the runtime's mission events, and `wait` for its end.

    python examples/drive_square.py [--connect tcp/127.0.0.1:7447] [--robot r1] [--side 0.04]

(endpoint and robot also from VIRGORT_CONNECT / VIRGORT_ROBOT). Exits 0 once the robot is
back within 3 cm of where it started.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import os

import virgort.client as vc


async def main(a: argparse.Namespace) -> None:
    async with vc.connect(a.robot, connect=a.connect, reply_timeout=10.0) as robot:
        start = (await robot.status()).pose
        assert start is not None, "no pose yet"
        s = a.side
        corners = [(start.x + s, start.y), (start.x + s, start.y + s),
                   (start.x, start.y + s), (start.x, start.y)]

        async def progress() -> None:
            async for ev in robot.events(vc.MISSION):
                print(f"{vc.event_type(ev)}: {ev}")

        printer = asyncio.create_task(progress())
        await asyncio.sleep(0.3)  # (the events subscriber reaches the runtime)
        mission = await robot.waypoints(corners)
        result = await robot.wait(mission, timeout=a.timeout)
        printer.cancel()
        end = (await robot.status()).pose
        assert end is not None
        off = math.hypot(end.x - start.x, end.y - start.y)
        print(f"mission {mission}: {result.ending}; {off * 100:.1f} cm from the start")
        assert result.reached, result
        assert off < 0.03, off


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", default=os.environ.get("VIRGORT_CONNECT", "tcp/127.0.0.1:7447"))
    p.add_argument("--robot", default=os.environ.get("VIRGORT_ROBOT", "r1"))
    p.add_argument("--side", type=float, default=0.04, help="side of the square, m")
    p.add_argument("--timeout", type=float, default=90.0, help="for the whole square, s")
    asyncio.run(main(p.parse_args()))
