"""Watch a fleet: every robot's status publications over one session, a line each, until
each robot has been heard from (subscriptions only: a read-only `viewer` may run it).

    python examples/watch_fleet.py [--connect EP] --robots r1,r2 [--seconds 10]

Exits 0 once every robot's runtime has published a status that says it is running.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import os

import virgort.client as vc


async def main(a: argparse.Namespace) -> None:
    robots = a.robots.split(",")
    heard: dict[str, int] = {}
    async with vc.connect_fleet(robots, connect=a.connect) as fleet:
        async def watch() -> None:
            async with contextlib.aclosing(fleet.statuses()) as statuses:
                async for rid, st in statuses:
                    p = st.pose
                    pose = "no pose" if p is None else f"({p.x:+.3f}, {p.y:+.3f}) m"
                    m = st.mission
                    print(f"{rid}: {st.mode.value} mission {m.id} {m.state.value} {pose}")
                    if st.running:
                        heard[rid] = heard.get(rid, 0) + 1
                    if set(heard) == set(robots):
                        return

        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(watch(), a.seconds)
    print(f"heard from {sorted(heard)} of {robots}")
    assert set(heard) == set(robots), f"never heard from {sorted(set(robots) - set(heard))}"


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", default=os.environ.get("VIRGORT_CONNECT", "tcp/127.0.0.1:7447"))
    p.add_argument("--robots", default=os.environ.get("VIRGORT_ROBOTS", "r1"),
                   help="comma-separated robot ids")
    p.add_argument("--seconds", type=float, default=10.0, help="give up after, s")
    asyncio.run(main(p.parse_args()))
