"""The simulated world put on a clock: `run_world` steps a `SimWorld` with absolute
deadlines, and `InProcessPlant` is one of its robots behind the runtime's `Plant`
interface (no Zenoh; on the virtual clock it runs far faster than real time).
"""

from __future__ import annotations

import asyncio

from virgort.messages import MagSample, PlantStatus, Pose, WheelCommand
from virgort.runtime.clock import Clock
from virgort.runtime.plant import PlantPorts
from virgort.sim.world import SimWorld


async def run_world(world: SimWorld, clock: Clock, *, until: float | None = None) -> None:
    """Step `world` on `clock` until cancelled (or until clock time `until`).

    The loop only wakes when a sample falls due; commands arriving in between make the
    world catch up first (`SimWorld.command(..., now=)`), so physics stays on its grid
    and every command takes effect at the step after it arrived.
    Samples go to the callbacks registered with `world.subscribe`.
    """
    world.start(clock.now())
    while until is None or world.t < until - 1e-9:
        deadline = world.next_emit_time()
        if until is not None:
            deadline = min(deadline, until)
        await clock.sleep_until(deadline)
        world.advance_to(clock.now() if until is None else min(clock.now(), until))


class InProcessPlant:
    """One robot of a `SimWorld` as a `Plant`.

    With `steps_world=True` (one robot per world) `run` also steps the world; when
    several plants share a world, make them with `steps_world=False` and run
    `run_world` once beside them.
    """

    def __init__(self, world: SimWorld, robot_id: str, clock: Clock, *,
                 steps_world: bool = True) -> None:
        self.world = world
        self.robot_id = robot_id
        self.robot = world.robots[robot_id]
        self.clock = clock
        self.steps_world = steps_world
        self._ports: PlantPorts | None = None
        world.subscribe(robot_id, on_mag=self._on_mag, on_pose=self._on_pose,
                        on_status=self._on_status)
        for other in world.robots:  # the neighbours' poses, as the world has them
            if other != robot_id:
                world.subscribe(other, on_pose=self._on_neighbour)

    # Callbacks run inside the world's stepping; Latest.send never blocks.
    def _on_mag(self, _rid: str, sample: MagSample) -> None:
        if self._ports is not None:
            self._ports.mag.send(sample)

    def _on_pose(self, _rid: str, sample: Pose) -> None:
        if self._ports is not None:
            self._ports.pose.send(sample)

    def _on_neighbour(self, rid: str, sample: Pose) -> None:
        if self._ports is not None:
            self._ports.neighbours.update(rid, sample)

    def _on_status(self, _rid: str, sample: PlantStatus) -> None:
        if self._ports is not None:
            self._ports.status.send(sample)

    async def run(self, ports: PlantPorts) -> None:
        self._ports = ports
        try:
            if self.steps_world:
                await run_world(self.world, self.clock)
            else:
                await asyncio.Event().wait()  # the world is stepped elsewhere
        finally:
            self._ports = None

    def command_wheels(self, cmd: WheelCommand) -> None:
        self.world.command(self.robot_id, cmd.left, cmd.right, now=self.clock.now())

    def link_ok(self) -> bool:
        return True

    def conflicts(self) -> tuple[str, ...]:
        return ()  # one process, one world: nobody else can drive this robot
