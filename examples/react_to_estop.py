"""React to an e-stop: a mission script notices when someone else (an operator, here a
second connection) latches the e-stop — from the runtime's safety events — waits for the
robot to stand still, clears the latch and carries its mission on to the end.

    python examples/react_to_estop.py [--connect EP] [--robot ID]

Exits 0 once the mission is reached after an e-stop that interrupted it.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import os

import virgort.client as vc
from virgort.runtime import journal as jr


async def operator(a: argparse.Namespace, after_s: float) -> None:
    """Someone else: e-stops the robot after a while, on a connection of its own."""
    await asyncio.sleep(after_s)
    async with vc.connect(a.robot, connect=a.connect, reply_timeout=10.0) as other:
        await other.estop()
        print("operator: e-stop")


async def standstill(robot: vc.Robot) -> None:
    async with contextlib.aclosing(robot.poses()) as poses:
        async for pose in poses:
            if abs(pose.v) < 1e-3:
                return


async def main(a: argparse.Namespace) -> None:
    async with vc.connect(a.robot, connect=a.connect, reply_timeout=10.0) as robot:
        start = (await robot.status()).pose
        assert start is not None, "no pose yet"
        goal = (start.x + 0.06, start.y)
        async with contextlib.aclosing(robot.events(vc.SAFETY)) as safety:
            await robot.reset()
            mission = await robot.goto(*goal)
            op = asyncio.create_task(operator(a, 1.0))
            async for ev in safety:
                if isinstance(ev, jr.Estopped):
                    break
        await op
        print("script: e-stop seen; waiting for the robot to stand still")
        await asyncio.wait_for(standstill(robot), 5)
        try:
            await robot.goto(*goal)
            raise AssertionError("a goto was accepted while e-stopped")
        except vc.Estopped as exc:
            print(f"script: as expected, {exc.code}")
        await robot.reset()
        mission = await robot.goto(*goal)  # reset leaves the robot paused: start again
        result = await robot.wait(mission, timeout=a.timeout)
        print(f"script: mission {mission} {result.ending}")
        assert result.reached, result


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", default=os.environ.get("VIRGORT_CONNECT", "tcp/127.0.0.1:7447"))
    p.add_argument("--robot", default=os.environ.get("VIRGORT_ROBOT", "r1"))
    p.add_argument("--timeout", type=float, default=60.0, help="for the mission, s")
    asyncio.run(main(p.parse_args()))
