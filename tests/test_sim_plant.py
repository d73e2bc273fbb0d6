"""The in-process plant and run_world on the virtual clock: rates, command timing, multi-robot."""

from __future__ import annotations

import asyncio
import itertools

import pytest

from virgort.config import VirgoConfig, with_overrides
from virgort.messages import WheelCommand
from virgort.runtime.clock import LoopClock, run_virtual
from virgort.runtime.plant import PlantPorts
from virgort.sim.plant import InProcessPlant, run_world
from virgort.sim.world import Box, SimWorld


def quiet() -> VirgoConfig:
    return with_overrides(VirgoConfig(), {"sim": {"mag_noise_ut": 0.0, "pose_noise_m": 0.0}})


async def drive_plant(plant: InProcessPlant, clock: LoopClock, seconds: float,
                      left: float, right: float, hz: float = 50.0) -> list:
    """Run the plant with a controller-like task commanding at `hz`; return mag samples."""
    ports = PlantPorts.create(clock)
    seen: list = []

    async def controller() -> None:
        t, seq = clock.now(), 0
        while clock.now() < seconds:
            seq += 1
            plant.command_wheels(WheelCommand(clock.now(), seq, left, right, "track"))
            item = ports.mag.peek()
            if item is not None and (not seen or seen[-1].seq != item.value.seq):
                seen.append(item.value)
            t += 1.0 / hz
            await clock.sleep_until(t)

    async with asyncio.TaskGroup() as tg:
        runner = tg.create_task(plant.run(ports), name="plant")
        await tg.create_task(controller(), name="controller")
        runner.cancel()
    return [ports, seen]


def test_plant_delivers_at_configured_rates_and_moves():
    """Over 2 s the plant sends ≈80 Hz mag, ≈100 Hz pose, ≥10 Hz status; pose follows wheels."""
    clock = LoopClock()
    world = SimWorld(quiet(), [], 1)
    world.add_robot("r1", 0.0, 0.0, 0.0)
    plant = InProcessPlant(world, "r1", clock)
    ports, _ = run_virtual(drive_plant(plant, clock, 2.0, 0.04, 0.04))
    assert abs(ports.mag.statistics().sent - 160) <= 2
    assert abs(ports.pose.statistics().sent - 200) <= 2
    assert ports.status.statistics().sent >= 20
    pose = ports.pose.peek().value
    assert pose.x == pytest.approx(0.04 * 2.0, abs=3e-3)
    assert pose.v == pytest.approx(0.04)
    assert plant.link_ok()


def test_plant_sample_times_are_on_the_clock_and_increasing():
    """Sample stamps are clock times, strictly increasing, spaced by about 1/mag_hz."""
    clock = LoopClock()
    world = SimWorld(quiet(), [], 1)
    world.add_robot("r1", 0.0, 0.0, 0.0)
    plant = InProcessPlant(world, "r1", clock)
    _, seen = run_virtual(drive_plant(plant, clock, 1.0, 0.0, 0.0, hz=200.0))
    times = [s.t for s in seen]
    gaps = [b - a for a, b in itertools.pairwise(times)]
    assert all(g > 0 for g in gaps)
    assert sum(gaps) / len(gaps) == pytest.approx(1 / 80, rel=0.05)


def test_command_takes_effect_on_the_next_physics_step():
    """A command given between plant wake-ups starts the wheels at the following step."""
    clock = LoopClock()
    world = SimWorld(quiet(), [], 1)
    r = world.add_robot("r1", 0.0, 0.0, 0.0)
    plant = InProcessPlant(world, "r1", clock)

    async def main() -> float:
        ports = PlantPorts.create(clock)
        task = asyncio.create_task(plant.run(ports))
        await clock.sleep_until(0.5031)
        plant.command_wheels(WheelCommand(clock.now(), 1, 0.03, 0.03))
        await clock.sleep_until(0.5032)
        moved_before = r.left
        await clock.sleep_until(0.52)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        return moved_before

    before = run_virtual(main())
    assert before == 0.0
    dt = world.dt
    # steps at 0.505, 0.510, 0.515, 0.520 each add accel·dt
    assert r.left == pytest.approx(min(0.03, 4 * world.cfg.sim.motor_accel_mps2 * dt))


def test_plant_without_commands_trips_watchdog_in_status():
    """A plant that stops hearing commands reports watchdog_stopped in its status."""
    clock = LoopClock()
    world = SimWorld(quiet(), [], 1)
    world.add_robot("r1", 0.0, 0.0, 0.0)
    plant = InProcessPlant(world, "r1", clock)

    async def main() -> PlantPorts:
        ports = PlantPorts.create(clock)
        task = asyncio.create_task(plant.run(ports))
        plant.command_wheels(WheelCommand(0.0, 1, 0.03, 0.03))
        await clock.sleep_until(1.0)
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        return ports

    ports = run_virtual(main())
    st = ports.status.peek().value
    assert st.watchdog_stopped and st.counters["watchdog_trips"] == 1


def test_run_world_serves_several_robots_through_callbacks():
    """One run_world steps a shared world; every robot's samples reach their callbacks."""
    clock = LoopClock()
    world = SimWorld(quiet(), [Box(0.5, 0.5, 0.08)], 1)
    got: dict[str, int] = {}
    for i in range(3):
        rid = f"r{i}"
        world.add_robot(rid, 0.0, 0.2 * i, 0.0)
        world.subscribe(rid, on_mag=lambda rid, _s: got.__setitem__(rid, got.get(rid, 0) + 1))
    plants = [InProcessPlant(world, f"r{i}", clock, steps_world=False) for i in range(3)]

    async def main() -> None:
        async with asyncio.TaskGroup() as tg:
            waiting = [tg.create_task(p.run(PlantPorts.create(clock))) for p in plants]
            await tg.create_task(run_world(world, clock, until=1.0))
            for task in waiting:  # these plants wait forever for the world: end them
                task.cancel()

    run_virtual(main())
    assert got == {"r0": 80, "r1": 80, "r2": 80}
    assert world.t == pytest.approx(1.0)
