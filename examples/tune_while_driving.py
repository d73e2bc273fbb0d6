"""Tune a parameter while driving: halve the cruise speed in the middle of a run and see
the robot slow down on its pose stream; the old value is put back at the end.

    python examples/tune_while_driving.py [--connect EP] [--robot ID]

Exits 0 once the robot has driven at the first speed, then at the second.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import os

import virgort.client as vc

KEY = "controller.cruise_speed_mps"


async def speed_reaches(robot: vc.Robot, low: float, high: float, timeout: float) -> float:
    """The first forward speed in [low, high] on the pose stream (m/s)."""
    async def watch() -> float:
        async with contextlib.aclosing(robot.poses()) as poses:
            async for pose in poses:
                if low <= pose.v <= high:
                    return pose.v
        raise AssertionError("pose stream ended")
    return await asyncio.wait_for(watch(), timeout)


async def main(a: argparse.Namespace) -> None:
    async with vc.connect(a.robot, connect=a.connect, reply_timeout=10.0) as robot:
        fast = (await robot.get_params())[KEY]
        slow = fast / 2
        start = (await robot.status()).pose
        assert start is not None, "no pose yet"
        await robot.reset()
        mission = await robot.goto(start.x + 0.5, start.y)
        try:
            v = await speed_reaches(robot, 0.9 * fast, 1.1 * fast, 15)
            print(f"driving at {v * 100:.1f} cm/s; setting {KEY} = {slow}")
            params = await robot.set_params({KEY: slow})
            assert params[KEY] == slow, params
            v = await speed_reaches(robot, 0.9 * slow, 1.1 * slow, 15)
            print(f"now at {v * 100:.1f} cm/s")
        finally:
            await robot.stop()
            await robot.set_params({KEY: fast})
        print(f"mission {mission} stopped; {KEY} back to {fast}")


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", default=os.environ.get("VIRGORT_CONNECT", "tcp/127.0.0.1:7447"))
    p.add_argument("--robot", default=os.environ.get("VIRGORT_ROBOT", "r1"))
    asyncio.run(main(p.parse_args()))
