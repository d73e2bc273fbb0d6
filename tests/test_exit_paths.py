"""Every way out of the runtime leaves the wheels commanded to zero, and from above the
stability speed it brakes first (no tumble): a task that raises (the plant's run, a
controller, commander or sensing step), and SIGINT to a real `virgort run` process.

(Shutdown, cancellation and SIGTERM are in test_runtime.py and test_zenoh_cli.py.)
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import signal
import time

import pytest

from virgort.config import VirgoConfig, load_config
from virgort.messages import MagSample, WheelCommand
from virgort.runtime.clock import LoopClock, run_virtual
from virgort.runtime.plant import PlantPorts
from virgort.runtime.runtime import Runtime
from virgort.sim.plant import InProcessPlant, run_world
from virgort.sim.world import SimRobot, SimWorld

FAIL_AT = 4.0  # s on the virtual clock: cruising (at 3 or 6 cm/s), far from the target


class Broken(Exception):
    """The injected failure (a plain exception, as a bug would raise)."""


class RecordingPlant(InProcessPlant):
    """The in-process plant, recording every wheel command; its world is stepped by a
    separate task so that the physics outlives the runtime (and shows a tumble)."""

    def __init__(self, world: SimWorld, clock: LoopClock, *, raise_at: float | None = None):
        super().__init__(world, "r1", clock, steps_world=False)
        self.commands: list[WheelCommand] = []
        self.raise_at = raise_at

    async def run(self, ports: PlantPorts) -> None:
        if self.raise_at is None:
            await super().run(ports)
            return
        self._ports = ports
        try:
            await self.clock.sleep_until(self.raise_at)
            raise Broken("plant run failed")
        finally:
            self._ports = None

    def command_wheels(self, cmd: WheelCommand) -> None:
        self.commands.append(cmd)
        super().command_wheels(cmd)


class TickRaises(Runtime):
    """The real runtime whose controller or commander step raises from FAIL_AT on."""

    broken: str = ""

    def _controller_tick(self, now: float) -> None:
        if self.broken == "controller" and now >= FAIL_AT:
            raise Broken("controller tick failed")
        super()._controller_tick(now)

    def _commander_tick(self, now: float) -> None:
        if self.broken == "commander" and now >= FAIL_AT:
            raise Broken("commander tick failed")
        super()._commander_tick(now)


class RaisingDetector:
    """Wraps the runtime's detector: the sensing path raises from FAIL_AT on."""

    def __init__(self, inner, clock: LoopClock):
        self._inner, self._clock = inner, clock

    def update(self, sample: MagSample, v: float | None = None):
        if self._clock.now() >= FAIL_AT:
            raise Broken("detector failed")
        return self._inner.update(sample, v)

    def __getattr__(self, name: str):
        return getattr(self._inner, name)


def _failing_run(cfg: VirgoConfig, where: str) -> tuple[SimRobot, RecordingPlant, float, float,
                                                        float]:
    """Drive toward a far target, break `where` at FAIL_AT; return the robot after the
    world ran on for 1.5 s, the plant, the speed just before the failure, when the
    runtime's run() ended and the speed 0.15 s after that."""

    async def main():
        clock = LoopClock()
        world = SimWorld(cfg, [], seed=3)
        world.add_robot("r1", 0.0, 0.0, 0.0)
        plant = RecordingPlant(world, clock, raise_at=FAIL_AT if where == "plant" else None)
        rt = TickRaises(cfg, plant, clock)
        rt.broken = where
        if where == "sensing":
            rt.detector = RaisingDetector(rt.detector, clock)  # type: ignore[assignment]
        sim = asyncio.create_task(run_world(world, clock))
        rt.goto(3.0, 0.0)
        task = asyncio.create_task(rt.run())
        await clock.sleep_until(FAIL_AT - 0.05)
        v_before = world.robots["r1"].v
        with pytest.raises(ExceptionGroup) as info:
            await task
        assert info.group_contains(Broken), info.value  # it ended because of our fault
        ended = clock.now()
        await clock.sleep(0.15)  # before the plant's 200 ms watchdog could act
        v_early = world.robots["r1"].v
        await clock.sleep(1.35)  # the plant outlives the runtime
        sim.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await sim
        return world.robots["r1"], plant, v_before, ended, v_early

    return run_virtual(main())


@pytest.mark.parametrize("where", ["plant", "controller", "commander", "sensing"])
@pytest.mark.parametrize("cruise", [0.03, 0.06])
def test_a_task_that_raises_leaves_the_wheels_at_zero(where: str, cruise: float) -> None:
    """A task of the runtime raising mid-motion ends run() with the error, and the last
    wheel command is (0, 0); from 6 cm/s (above the stability speed) the wheels are
    ramped down first, so the ball does not tumble."""
    cfg = load_config(None, [f"controller.cruise_speed_mps={cruise}"])
    robot, plant, v_before, ended, v_early = _failing_run(cfg, where)
    assert v_before > 0.9 * cruise  # it was cruising when the task failed
    last = plant.commands[-1]
    assert (last.left, last.right) == (0.0, 0.0), last
    assert last.reason == "shutdown"
    assert not robot.tumbled and abs(robot.v) < 1e-6
    # Stopped by the runtime's own zero, before the plant's watchdog could have done it.
    assert abs(v_early) < 1e-6
    # Nothing commanded the wheels after run() ended.
    assert last.t <= ended + 1e-9
    if cruise > cfg.avoidance.stability_speed_mps:
        after = [c for c in plant.commands if c.t >= FAIL_AT - 1e-9]
        speeds = [0.5 * (c.left + c.right) for c in after]
        # Braked: intermediate speeds on the way down, never a jump from cruise to zero.
        assert any(0.01 < s < 0.9 * cruise for s in speeds), speeds[:10]


# --------------------------------------------------------------------------- SIGINT


@pytest.mark.zenoh
@pytest.mark.slow
def test_sigint_to_virgort_run_mid_motion_stops_the_wheels_without_tumble() -> None:
    """SIGINT to a real `virgort run` cruising at 6 cm/s (above the stability speed):
    exit 0, the last wheel command it published is (0, 0), the commands on the way down
    ramp (a brake, not an abrupt stop), the plant's speed reaches zero and it never
    reports a tumble."""
    from tests.helpers import Procs, Watch, start_mission, wait

    p = Procs(run_args=["--set", "controller.cruise_speed_mps=0.06"])
    try:
        with p.session() as s:
            w = Watch(s, "r1")
            start_mission(p, w, "2.0", "0.0")
            assert wait(lambda: w.poses[-1][1].v > 0.055, 10), "never reached 6 cm/s"
            t0 = time.monotonic()
            p.procs["run"].send_signal(signal.SIGINT)
            rc = p.procs["run"].wait(10)
            took = time.monotonic() - t0
            assert rc == 0, p.procs["run"].stderr.read() if p.procs["run"].stderr else ""
            assert wait(lambda: w.stopped_after(t0) is not None, 5)
            # Let any late status arrive: wait for one plant status after the stop.
            t_stop = time.monotonic()
            assert wait(lambda: any(t > t_stop for t, _ in w.status), 5)
            wheels = [c for t, c in w.wheels if t >= t0]
            last = w.wheels[-1][1]
            assert (last.left, last.right) == (0.0, 0.0), last
            speeds = [0.5 * (c.left + c.right) for c in wheels]
            assert any(0.01 < v < 0.05 for v in speeds), speeds
            assert not any(st.tumbled for _, st in w.status)
            # The runtime's own zero, not the plant's watchdog, stopped the wheels (plant
            # time: the first standstill pose precedes any watchdog edge).
            t_still = next(q.t for t, q in w.poses if t >= t0 and abs(q.v) < 1e-3)
            trips = [st.t for t, st in w.status if t >= t0 and st.watchdog_stopped]
            assert not trips or t_still < trips[0], (t_still, trips[:1])
            print(f"\nSIGINT at 6 cm/s: exit 0 after {took:.2f} s, {len(wheels)} commands on "
                  f"the way down, plant stopped after {w.stopped_after(t0):.2f} s")
    finally:
        p.close()


def test_sigint_with_the_runtime_starved_of_cpu_still_brakes_without_tumble() -> None:
    """SIGINT at 6 cm/s, then the `virgort run` process frozen (SIGSTOP) for 30 ms out of
    every 40 while it brakes, as a loaded machine starves it: a tick that comes late must
    not take the whole lost time's braking in one command (one late tick of 20 ms at
    0.15 m/s² is a 3 mm/s jump the ball sees within one 5 ms physics step, 0.6 m/s²,
    tumble at 0.5). Exit 0, the last command (0, 0), no tumble."""
    from tests.helpers import Procs, Watch, start_mission, wait

    p = Procs(run_args=["--set", "controller.cruise_speed_mps=0.06"])
    try:
        with p.session() as s:
            w = Watch(s, "r1")
            start_mission(p, w, "2.0", "0.0")
            assert wait(lambda: w.poses[-1][1].v > 0.055, 10), "never reached 6 cm/s"
            run = p.procs["run"]
            t0 = time.monotonic()
            run.send_signal(signal.SIGINT)
            freezes = 0
            while run.poll() is None and time.monotonic() - t0 < 5.0:
                run.send_signal(signal.SIGSTOP)
                time.sleep(0.03)
                run.send_signal(signal.SIGCONT)
                freezes += 1
                time.sleep(0.01)
            run.send_signal(signal.SIGCONT)
            rc = run.wait(10)
            assert rc == 0, run.stderr.read() if run.stderr else ""
            assert freezes >= 5, freezes  # the braking was starved, not over at once
            assert wait(lambda: w.stopped_after(t0) is not None, 5)
            t_stop = time.monotonic()
            assert wait(lambda: any(t > t_stop for t, _ in w.status), 5)
            last = w.wheels[-1][1]
            assert (last.left, last.right) == (0.0, 0.0), last
            tumbles = [st for _, st in w.status if st.tumbled]
            assert not tumbles, tumbles[0]
            wheels = [0.5 * (c.left + c.right) for t, c in w.wheels if t >= t0]
            steps = [a - b for a, b in itertools.pairwise(wheels) if a > 0.045]
            # one period's braking at 0.15 m/s² per command, however late the tick
            assert max(steps) <= 0.15 * 0.01 + 1e-9, max(steps)
            print(f"\nstarved SIGINT at 6 cm/s: {freezes} freezes, largest step down above "
                  f"the stability speed {max(steps, default=0.0) * 1000:.2f} mm/s")
    finally:
        p.close()
