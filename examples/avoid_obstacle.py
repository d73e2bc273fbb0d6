"""Visit waypoints and print every avoidance: each obstacle the detector flags and each
step of the stop-turn-go protocol, as the runtime publishes them, while `wait` follows
the mission to its end.

    virgort sim --scenario examples/obstacle.toml    # a steel box on the way
    virgort run
    python examples/avoid_obstacle.py [--connect EP] [--robot ID] [--to X,Y ...]

Exits 0 once the last waypoint is reached after at least one avoidance.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import os

import virgort.client as vc
from virgort.runtime import journal as jr


async def main(a: argparse.Namespace) -> None:
    async with vc.connect(a.robot, connect=a.connect, reply_timeout=10.0) as robot:
        seen: list[vc.RuntimeEvent] = []

        async def avoidances() -> None:
            async for ev in robot.events(vc.AVOIDANCE):
                seen.append(ev)
                if isinstance(ev, jr.DetectionRecord):
                    where = "?" if ev.distance is None else f"{ev.distance * 100:.1f} cm"
                    print(f"t={ev.t:.2f} s obstacle at {math.degrees(ev.alpha):+.0f}°, {where}")
                elif isinstance(ev, jr.TransitionEvent):
                    tr = ev.transition
                    print(f"t={ev.t:.2f} s {tr.from_mode.value} → {tr.to_mode.value} ({tr.reason})")

        printer = asyncio.create_task(avoidances())
        await asyncio.sleep(0.3)  # (the events subscriber reaches the runtime)
        await robot.reset()  # whatever the robot was left in; the mission lifts the pause
        mission = await robot.waypoints(a.to)
        result = await robot.wait(mission, timeout=a.timeout)
        await asyncio.sleep(0.2)
        printer.cancel()
        turns = [e for e in seen if isinstance(e, jr.TransitionEvent)
                 and e.transition.to_mode.value == "turning"]
        print(f"mission {mission}: {result.ending} after {len(turns)} avoidance(s)")
        assert result.reached, result
        assert turns, "no avoidance on the way"


def _point(text: str) -> tuple[float, float]:
    x, y = text.split(",")
    return float(x), float(y)


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", default=os.environ.get("VIRGORT_CONNECT", "tcp/127.0.0.1:7447"))
    p.add_argument("--robot", default=os.environ.get("VIRGORT_ROBOT", "r1"))
    p.add_argument("--to", type=_point, action="append", metavar="X,Y",
                   help="a waypoint, m (repeatable; default 0.4,0)")
    p.add_argument("--timeout", type=float, default=120.0, help="for the mission, s")
    args = p.parse_args()
    args.to = args.to or [(0.4, 0.0)]
    asyncio.run(main(args))
