"""The runtime's holds, on the virtual clock against the real simulated plant: an input
that never came, a safe stop that names what is stale now, a goto while held, the
mission id in status at once, a pose that jumps, a conflicting second driver, and the
status mode while held. Each test fails on the code before the fix it guards."""

from __future__ import annotations

import asyncio
import dataclasses
import itertools
import logging
import math
from dataclasses import dataclass, field

import pytest

from virgort.config import load_config, with_overrides
from virgort.control import avoidance as av
from virgort.errors import CommandError
from virgort.messages import Pose, WheelCommand
from virgort.runtime.clock import LoopClock, run_virtual
from virgort.runtime.plant import PlantPorts
from virgort.runtime.runtime import Runtime
from virgort.sim.plant import InProcessPlant
from virgort.sim.world import SimWorld


@dataclass
class ScriptedPlant:
    """The real in-process plant with faults scripted at its edge (times in clock s):
    a stream that never arrives or stops, a link that comes up late or drops, poses
    shifted from some time on (a second simulator's), and conflicts reported."""

    inner: InProcessPlant
    silent: dict[str, tuple[float, float]] = field(default_factory=dict)  # port: [from, to)
    link_down: tuple[float, float] = (0.0, 0.0)
    pose_shift: tuple[float, float] = (math.inf, 0.0)  # from t, dx (m)
    conflict: tuple[float, float, tuple[str, ...]] = (math.inf, math.inf, ())
    commands: list[WheelCommand] = field(default_factory=list)

    def _now(self) -> float:
        return self.inner.clock.now()

    async def run(self, ports: PlantPorts) -> None:
        gated = PlantPorts.create(self.inner.clock)
        plant = self

        class Gate:
            def __init__(self, name: str, real):
                self.name, self.real = name, real

            def send(self, value, *, t=None):
                lo, hi = plant.silent.get(self.name, (math.inf, math.inf))
                now = plant._now()
                if lo <= now < hi:
                    return None
                if self.name == "pose" and now >= plant.pose_shift[0]:
                    value = dataclasses.replace(value, x=value.x + plant.pose_shift[1])
                return self.real.send(value, t=t)

        gated.mag = Gate("mag", ports.mag)  # type: ignore[assignment]
        gated.pose = Gate("pose", ports.pose)  # type: ignore[assignment]
        gated.status = ports.status
        await self.inner.run(gated)

    def command_wheels(self, cmd: WheelCommand) -> None:
        self.commands.append(cmd)
        self.inner.command_wheels(cmd)

    def link_ok(self) -> bool:
        lo, hi = self.link_down
        return not (lo <= self._now() < hi)

    def conflicts(self) -> tuple[str, ...]:
        lo, hi, names = self.conflict
        return names if lo <= self._now() < hi else ()


def _rig(cfg=None, **faults):
    cfg = cfg or load_config()
    clock = LoopClock()
    world = SimWorld(cfg, [], seed=5)
    world.add_robot("r1", 0.0, 0.0, 0.0)
    plant = ScriptedPlant(InProcessPlant(world, "r1", clock), **faults)
    return clock, world, plant, Runtime(cfg, plant, clock)


async def _sample(rt: Runtime, clock: LoopClock, until: float, every: float = 0.05,
                  actions: dict[float, object] | None = None) -> list[dict]:
    """Run the runtime until `until`, doing `actions` (time → callable) on the way and
    returning (t, status) samples."""
    pending = sorted((actions or {}).items())
    task = asyncio.create_task(rt.run())
    out = []
    while clock.now() < until:
        await clock.sleep(every)
        while pending and clock.now() >= pending[0][0]:
            pending.pop(0)[1]()  # type: ignore[operator]
        out.append(rt.status())
    rt.shutdown()
    await task
    return out


def test_a_sensor_that_never_reports_holds_the_robot_at_its_own_age() -> None:
    """A dead magnetometer beside a live pose: the robot does not start without it, and
    it is named stale after the sensor's own max age, not after the whole start-up
    grace (the robot never drives blind)."""
    cfg = with_overrides(load_config(), {"safety": {"startup_grace_s": 2.0}})

    async def main():
        clock, world, _plant, rt = _rig(cfg, silent={"mag": (0.0, math.inf)})
        rt.goto(0.5, 0.0)
        st = await _sample(rt, clock, 3.0)
        return world.robots["r1"], st

    robot, st = run_virtual(main())
    assert math.hypot(robot.x, robot.y) < 1e-4, "drove with no magnetometer"
    assert st[-1]["safe_stop"] == "stale:sensor" and st[-1]["stale"] == ["sensor"]


def test_the_safe_stop_names_what_is_stale_now() -> None:
    """The link drops, then the sensor stops too, then the link comes back: the stop's
    name follows what is stale now instead of keeping the first one."""

    async def main():
        clock, _world, _plant, rt = _rig(link_down=(1.0, 1.6), silent={"mag": (1.2, math.inf)})
        rt.goto(0.5, 0.0)
        return await _sample(rt, clock, 3.0)

    st = run_virtual(main())
    names = [s["safe_stop"] for s in st if s["safe_stop"]]
    assert names[0] == "stale:link"
    assert "stale:link,sensor" in names
    assert names[-1] == "stale:sensor" and st[-1]["stale"] == ["sensor"]


def test_goto_while_the_plant_is_absent_is_refused_with_the_reason() -> None:
    """No plant link: goto is refused as `held`, naming why, and nothing starts later
    when the plant turns up."""

    async def main():
        clock, world, _plant, rt = _rig(link_down=(0.0, 3.0),
                                       silent={"mag": (0.0, 3.0), "pose": (0.0, 3.0)})
        task = asyncio.create_task(rt.run())
        await clock.sleep(1.0)
        with pytest.raises(CommandError) as exc:
            rt.goto(0.3, 0.0)
        await clock.sleep(4.0)  # the plant is back at 3 s
        rt.shutdown()
        await task
        return exc.value, world.robots["r1"], rt.status()

    err, robot, st = run_virtual(main())
    assert err.code == "held" and "link" in str(err)
    assert st["mission"]["state"] == "idle" and math.hypot(robot.x, robot.y) < 1e-3


def test_a_running_mission_resumes_after_a_safe_stop_and_says_so(caplog) -> None:
    """A pose outage mid-mission: a controlled stop named stale:pose, then the mission
    resumes after recover_s with a log line that says it is resuming."""
    cfg = load_config()

    async def main():
        clock, world, _plant, rt = _rig(cfg, silent={"pose": (3.0, 4.0)})
        rt.goto(1.0, 0.0)
        st = await _sample(rt, clock, 8.0)
        return world.robots["r1"], st

    with caplog.at_level(logging.WARNING, logger="virgort.runtime"):
        _robot, st = run_virtual(main())
    stops = [s for s in st if s["safe_stop"] == "stale:pose"]
    assert stops and all(s["mode"] == "safe_stop" for s in stops)
    assert st[-1]["safe_stop"] is None and st[-1]["mission"]["state"] == "active"
    assert st[-1]["pose"]["v_mps"] > 0.01, "did not resume"
    assert any("resuming mission 1" in r.getMessage() for r in caplog.records)
    assert any("input ok again: pose" in r.getMessage() for r in caplog.records)


def test_status_shows_the_new_mission_as_soon_as_goto_returns() -> None:
    """The goto's return value is the new mission's id and status already shows it."""

    async def main():
        clock, _world, _plant, rt = _rig()
        task = asyncio.create_task(rt.run())
        first = rt.goto(0.05, 0.0)
        await clock.sleep(5.0)
        reached = rt.status()["mission"]
        second = rt.goto(0.3, 0.0)
        now = rt.status()["mission"]
        rt.shutdown()
        await task
        return first, reached, second, now

    first, reached, second, now = run_virtual(main())
    assert reached == {**reached, "state": "reached", "id": first}
    assert second == first + 1
    assert now["id"] == second and now["state"] == "active" and now["goal"] is None


def test_a_pose_jump_holds_until_reset_and_reset_does_not_restart() -> None:
    """Poses from somewhere else (a second simulator 40 cm away): a safe stop named
    pose_jump, latched; reset leaves the robot paused; resume drives again."""

    async def main():
        clock, _world, _plant, rt = _rig(pose_shift=(2.0, 0.4))
        rt.goto(1.5, 0.0)
        st = await _sample(rt, clock, 9.0, actions={
            5.0: rt.reset, 7.0: rt.resume})
        return st

    st = run_virtual(main())

    def at(t):
        return min(st, key=lambda s: abs(s["t"] - t))

    assert at(4.9)["safe_stop"] == "pose_jump" and at(4.9)["wheels"]["left_mps"] == 0.0
    assert at(6.9)["mode"] == "paused" and at(6.9)["wheels"]["left_mps"] == 0.0
    assert at(9.0)["safe_stop"] is None and at(9.0)["wheels"]["left_mps"] > 0.0


def test_a_conflict_holds_even_an_idle_robot_and_lifts_when_gone() -> None:
    """Another runtime for this id (the plant reports it): a safe stop named for it,
    goto refused while it lasts; once it is gone the mission goes on."""

    async def main():
        clock, _world, _plant, rt = _rig(conflict=(2.0, 4.0, ("runtime",)))
        rt.goto(1.0, 0.0)
        refused = []

        def try_goto():
            try:
                rt.goto(1.0, 0.0)
            except CommandError as exc:
                refused.append(exc.code)

        st = await _sample(rt, clock, 7.0, actions={3.0: try_goto})
        return st, refused

    st, refused = run_virtual(main())
    during = [s for s in st if 2.5 <= s["t"] < 4.0]
    assert during and all(s["safe_stop"] == "conflict:runtime" for s in during)
    assert during[-1]["wheels"] == {"left_mps": 0.0, "right_mps": 0.0}
    assert refused == ["held"]
    assert st[-1]["safe_stop"] is None and st[-1]["wheels"]["left_mps"] > 0.0


@pytest.mark.parametrize(("verb", "mode"), [("estop", "estopped"), ("stop", "paused")])
def test_status_mode_shows_the_hold(verb: str, mode: str) -> None:
    """While e-stopped or paused, status says so rather than `tracking`."""

    async def main():
        clock, _world, _plant, rt = _rig()
        rt.goto(1.0, 0.0)
        return await _sample(rt, clock, 4.0, actions={2.0: getattr(rt, verb)})

    st = run_virtual(main())
    assert st[10]["mode"] == "tracking"
    assert st[-1]["mode"] == mode and st[-1]["avoid_mode"] == "tracking"


@pytest.mark.parametrize(("offset", "stays_done"), [(0.025, True), (0.029, True),
                                                    (0.031, False), (0.05, False)])
def test_done_has_hysteresis_at_the_zone_edge(offset: float, stays_done: bool) -> None:
    """Reached (zone 2 cm): nudged to 2.5 cm it stays DONE; only past 1.5 zones does it
    track again (before, 2.01 cm restarted tracking and the mode chattered)."""
    cfg = load_config()
    p = av.AvoidParams.from_config(cfg.avoidance, cfg.controller, cfg.robot, cfg.drivetrain)
    state = av.AvoidState(mode=av.Mode.DONE, since=0.0)
    pose = Pose(t=1.0, seq=1, x=-offset, y=0.0, yaw=0.0)
    new, out, _ = av.step(state, 1.0, pose, (0.0, 0.0), p, True)
    assert (new.mode is av.Mode.DONE) is stays_done
    if stays_done:
        assert out.left == 0.0 and out.right == 0.0


@pytest.mark.parametrize(("cruise", "zero_at_once"), [(0.03, True), (0.06, False)])
def test_estop_commands_zero_at_once_below_the_stability_speed(cruise: float,
                                                                zero_at_once: bool) -> None:
    """At 3 cm/s (below the 4 cm/s stability speed) the e-stop's own command is (0, 0):
    the wheels are commanded to zero within the call, not over a few drivetrain ticks.
    At 6 cm/s it brakes instead, and the ball does not tumble."""
    cfg = with_overrides(load_config(), {"controller": {"cruise_speed_mps": cruise}})

    async def main():
        clock, world, plant, rt = _rig(cfg)
        rt.goto(2.0, 0.0)
        task = asyncio.create_task(rt.run())
        await clock.sleep(4.0)
        n = len(plant.commands)
        rt.estop()
        first = plant.commands[n]
        await clock.sleep(2.0)
        rt.shutdown()
        await task
        return first, world.robots["r1"]

    first, robot = run_virtual(main())
    assert first.reason == "estop"
    assert (first.left == 0.0 and first.right == 0.0) is zero_at_once, first
    assert robot.tumble is None


@pytest.mark.parametrize("at", [4.0, 4.005, 4.01])
def test_a_stop_in_the_same_instant_as_a_drivetrain_tick_keeps_the_braking_rate(
        at: float) -> None:
    """An e-stop from 6 cm/s issued at the very instant the drivetrain has just stepped
    (and half a period later): above the stability speed the commanded speed never falls
    faster than the braking deceleration. (A second slew step in the same instant used to
    take a whole period.)"""
    cfg = with_overrides(load_config(), {"controller": {"cruise_speed_mps": 0.06}})

    async def main():
        clock, world, plant, rt = _rig(cfg)
        rt.goto(2.0, 0.0)
        task = asyncio.create_task(rt.run())
        await clock.sleep_until(at)
        await asyncio.sleep(0)  # let the tasks due now run first
        n = len(plant.commands)
        rt.estop()
        await clock.sleep(1.0)
        rt.shutdown()
        await task
        return plant.commands[n - 1:], rt.p, world.robots["r1"]

    cmds, p, robot = run_virtual(main())
    assert cmds[1].reason == "estop" and 0.5 * (cmds[0].left + cmds[0].right) > 0.055
    for a, b in itertools.pairwise(cmds):
        v_a = 0.5 * (a.left + a.right)
        if v_a <= p.stability_speed:
            break  # below it the final zero may be abrupt (no tumble there)
        drop = v_a - 0.5 * (b.left + b.right)
        assert drop <= p.brake_decel * (b.t - a.t) + 1e-12, (a, b)
    assert robot.tumble is None
