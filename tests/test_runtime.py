"""The runtime against the in-process simulated plant on the virtual clock: missions,
staleness stops, shutdown, commands."""

from __future__ import annotations

import asyncio
import math
from dataclasses import dataclass, field

import pytest

from virgort.config import VirgoConfig, load_config
from virgort.errors import CommandError, ConfigError
from virgort.messages import WheelCommand
from virgort.runtime.clock import LoopClock, run_virtual
from virgort.runtime.plant import PlantPorts
from virgort.runtime.runtime import Runtime
from virgort.sim.plant import InProcessPlant, run_world
from virgort.sim.world import Box, SimWorld


@dataclass
class FaultyPlant:
    """The real in-process plant with a fault at its edge: after `cut_at` seconds the
    chosen stream ('mag' or 'pose') stops reaching the runtime."""

    inner: InProcessPlant
    cut: str | None = None
    cut_at: float = math.inf
    commands: list[WheelCommand] = field(default_factory=list)

    async def run(self, ports: PlantPorts) -> None:
        clock = self.inner.clock
        gated = PlantPorts.create(clock)
        gated.mag, gated.pose, gated.status = ports.mag, ports.pose, ports.status
        if self.cut:
            real = getattr(ports, self.cut)

            class Gate:
                def send(_self, value, *, t=None):
                    if clock.now() < self.cut_at:
                        return real.send(value, t=t)
                    return None

            setattr(gated, self.cut, Gate())
        await self.inner.run(gated)

    def command_wheels(self, cmd: WheelCommand) -> None:
        self.commands.append(cmd)
        self.inner.command_wheels(cmd)

    def link_ok(self) -> bool:
        return True

    def conflicts(self) -> tuple[str, ...]:
        return ()


def _setup(cfg: VirgoConfig, obstacles=(), cut=None, cut_at=math.inf):
    clock = LoopClock()
    world = SimWorld(cfg, list(obstacles), seed=3)
    world.add_robot("r1", 0.0, 0.0, 0.0)
    plant = FaultyPlant(InProcessPlant(world, "r1", clock), cut, cut_at)
    return clock, world, plant, Runtime(cfg, plant, clock)


async def _run_until(rt: Runtime, clock: LoopClock, t_end: float, stop_when=None, *,
                     on_tick=None, step: float = 0.05) -> None:
    task = asyncio.create_task(rt.run())
    while clock.now() < t_end:
        await clock.sleep(step)
        if on_tick is not None:
            on_tick(clock.now())
        if stop_when is not None and stop_when():
            break
    rt.shutdown()
    await task


def test_goto_reaches_target_and_stops() -> None:
    """A goto with no obstacle ends 'reached', inside the waypoint zone, wheels at zero."""
    cfg = load_config()

    async def main():
        clock, world, plant, rt = _setup(cfg)
        rt.goto(0.4, 0.1)
        await _run_until(rt, clock, 40.0, lambda: rt.mission_state != "active" and
                         clock.now() > 1.0)
        return world.robots["r1"], rt, plant

    robot, rt, plant = run_virtual(main())
    assert rt.mission_state == "reached"
    assert math.hypot(robot.x - 0.4, robot.y - 0.1) <= cfg.controller.waypoint_zone_m + 0.01
    assert plant.commands[-1].is_stop


def test_waypoint_list_visited_in_order() -> None:
    """Waypoints are visited in order and the mission ends at the last one."""
    cfg = load_config()

    async def main():
        clock, world, _plant, rt = _setup(cfg)
        rt.set_waypoints([(0.3, 0.0), (0.3, 0.3)])
        await _run_until(rt, clock, 60.0, lambda: rt.mission_state != "active" and
                         clock.now() > 1.0)
        return world.robots["r1"], rt

    robot, rt = run_virtual(main())
    reached = [e["index"] for e in rt.events if e["type"] == "waypoint_reached"]
    assert reached == [0] and rt.mission_state == "reached"
    assert math.hypot(robot.x - 0.3, robot.y - 0.3) < 0.04


@pytest.mark.parametrize("stream", ["mag", "pose"])
def test_stale_input_brings_controlled_stop(stream: str) -> None:
    """When the magnetometer or the pose stops arriving mid-motion, the robot stops
    (no tumble) and the status names the stale input."""
    cfg = load_config()

    async def main():
        clock, world, _plant, rt = _setup(cfg, cut=stream, cut_at=4.0)
        rt.goto(2.0, 0.0)
        await _run_until(rt, clock, 7.0)
        return world.robots["r1"], rt

    robot, rt = run_virtual(main())
    want = "sensor" if stream == "mag" else "pose"
    assert rt.safe_stop is not None and want in rt.safe_stop
    assert abs(robot.v) < 1e-3 and not robot.tumbled
    assert any(e["type"] == "safe_stop" for e in rt.events)


def test_shutdown_leaves_wheels_at_zero_mid_motion() -> None:
    """Shutting down while driving commands zero wheels as the last word."""
    cfg = load_config()

    async def main():
        clock, _world, plant, rt = _setup(cfg)
        rt.goto(2.0, 0.0)
        await _run_until(rt, clock, 3.0)
        return plant

    plant = run_virtual(main())
    assert max(c.left for c in plant.commands) > 0.02  # it was moving
    assert plant.commands[-1].is_stop and plant.commands[-1].reason == "shutdown"


def test_cancellation_also_stops_wheels() -> None:
    """Cancelling run() (not a clean shutdown) still ends with a stop command."""
    cfg = load_config()

    async def main():
        clock, _world, plant, rt = _setup(cfg)
        rt.goto(2.0, 0.0)
        task = asyncio.create_task(rt.run())
        await clock.sleep(3.0)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        return plant

    plant = run_virtual(main())
    assert plant.commands[-1].is_stop


def test_estop_latches_until_reset() -> None:
    """estop stops at once and refuses a resume; reset clears it but (ISO 13850) does not
    restart the robot: it stays still until a fresh resume, then the mission goes on."""
    cfg = load_config()

    async def main():
        clock, world, plant, rt = _setup(cfg)
        rt.goto(1.0, 0.0)
        task = asyncio.create_task(rt.run())
        await clock.sleep(3.0)
        v_moving = world.robots["r1"].v
        rt.estop()
        assert plant.commands[-1].reason == "estop"
        with pytest.raises(CommandError) as refused:
            rt.resume()
        await clock.sleep(2.0)
        v_held = world.robots["r1"].v
        rt.reset()
        await clock.sleep(2.0)
        v_after_reset = world.robots["r1"].v
        mode_after_reset = rt.status()["mode"]
        rt.resume()
        await clock.sleep(2.0)
        v_after_resume = world.robots["r1"].v
        rt.shutdown()
        await task
        return (v_moving, refused.value.code, v_held, v_after_reset, mode_after_reset,
                v_after_resume, rt.mission_state)

    v_moving, code, v_held, v_reset, mode_reset, v_resume, state = run_virtual(main())
    assert v_moving > 0.01 and code == "estopped"
    assert v_held == 0.0
    assert v_reset == 0.0 and mode_reset == "paused"  # reset alone never moves it
    assert v_resume > 0.01 and state == "active"


def test_set_params_validates_and_names_field() -> None:
    """Run-time parameter changes are validated; a bad one names the field."""
    cfg = load_config()

    async def main() -> None:
        _clock, _world, _plant, rt = _setup(cfg)
        new = rt.set_params({"controller.cruise_speed_mps": 0.02})
        assert new["controller.cruise_speed_mps"] == 0.02
        with pytest.raises(ConfigError, match="cruise_speed_mps"):
            rt.set_params({"controller.cruise_speed_mps": -1})
        with pytest.raises(ConfigError, match=r"robot\.track_m"):
            rt.set_params({"robot.track_m": 0.05})
        assert rt.cfg.controller.cruise_speed_mps == 0.02  # the bad change lost nothing

    run_virtual(main())


def test_obstacle_avoided_with_stop_from_sensing_path() -> None:
    """A box on the path is detected, the stop goes out at the detection instant, the
    robot turns away and still reaches the target without contact."""
    cfg = load_config()

    async def main():
        clock, world, plant, rt = _setup(cfg, obstacles=[Box(0.4, -0.05, 0.08)])
        rt.goto(0.8, 0.0)
        await _run_until(rt, clock, 60.0, lambda: rt.mission_state != "active" and
                         clock.now() > 1.0)
        return world.robots["r1"], rt, plant

    robot, rt, plant = run_virtual(main())
    assert rt.mission_state == "reached" and robot.contacts == 0 and not robot.tumbled
    ev = rt.avoidance_events[0]
    assert ev["turn"] == "ccw"
    # The first braking command carries the detection's timestamp exactly.
    first_brake = next(c for c in plant.commands if c.reason in ("brake", "stop"))
    assert first_brake.t == pytest.approx(ev["t_s"], abs=1e-4)


def test_shutdown_from_speed_brakes_instead_of_tumbling() -> None:
    """A shutdown while driving faster than the stability speed brakes to a standstill
    before exiting, so the ball does not tumble, and the last command is zero."""
    cfg = load_config(None, ["controller.cruise_speed_mps=0.06"])

    async def main():
        clock, world, plant, rt = _setup(cfg)
        rt.goto(3.0, 0.0)
        task = asyncio.create_task(rt.run())
        await clock.sleep(4.0)
        v_before = world.robots["r1"].v
        t0 = clock.now()
        rt.shutdown()
        await task
        # The plant outlives the runtime: let it act on the last command.
        await run_world(world, clock, until=clock.now() + 0.5)
        return v_before, clock.now() - t0, world.robots["r1"], plant

    v_before, took, robot, plant = run_virtual(main())
    assert v_before > 0.055
    assert not robot.tumbled and abs(robot.v) < 1e-6
    assert plant.commands[-1].is_stop and took < 2.0


# --------------------------------------------------------------------------- edge cases
# Each reproduces a failure found in review (an ordinary command or setting that used to
# end in a contact, a tumble or a half-applied change).


def _box_run(cfg: VirgoConfig, on_tick_factory):
    async def main():
        clock, world, _plant, rt = _setup(cfg, obstacles=[Box(0.4, -0.05, 0.08)])
        rt.goto(0.8, 0.0)
        await _run_until(rt, clock, 80.0,
                         lambda: rt.mission_state != "active" and clock.now() > 1.0,
                         on_tick=on_tick_factory(rt), step=0.01)
        return world.robots["r1"], rt

    return run_virtual(main())


@pytest.mark.parametrize("estop_at", [10.66, 10.70, 10.72])
def test_obstacle_seen_during_estop_is_avoided_after_reset(estop_at: float) -> None:
    """An obstacle flagged while the robot is e-stopped is not forgotten: after reset the
    stop-turn-go runs and the robot still reaches the target without contact."""
    cfg = load_config()

    state = {"estopped": None, "reset": None, "resumed": None}

    def factory(rt):
        def tick(t):
            if state["estopped"] is None and t >= estop_at:
                rt.estop()
                state["estopped"] = t
            elif state["estopped"] is not None and state["reset"] is None and \
                    t >= estop_at + 3.0:
                rt.reset()  # clears the latch; the robot stays still until resumed
                state["reset"] = t
            elif state["reset"] is not None and state["resumed"] is None and \
                    t >= estop_at + 3.5:
                rt.resume()
                state["resumed"] = t
        return tick

    robot, rt = _box_run(cfg, factory)
    assert state["resumed"] is not None, "the e-stop was never reset and resumed"
    assert rt.mission_state == "reached" and robot.contacts == 0
    assert rt.avoidance_events, "the obstacle was never avoided"
    # The trigger fired: the obstacle was flagged while e-stopped, before the reset.
    assert state["estopped"] is not None and state["reset"] is not None
    assert state["estopped"] <= rt.detections[0]["t_s"] < state["reset"], (
        state, rt.detections[0])


@pytest.mark.parametrize("mode", ["stopped", "turning", "detour"])
def test_goto_during_the_protocol_does_not_cancel_it(mode: str) -> None:
    """A goto arriving mid stop-turn-go lets the protocol finish: no contact."""
    cfg = load_config()

    sent = {"done": False}

    def factory(rt):
        def tick(t):
            if not sent["done"] and rt.avoid.peek().value.mode.value == mode:
                rt.goto(0.8, 0.0)
                sent["done"] = True
        return tick

    robot, rt = _box_run(cfg, factory)
    assert sent["done"], f"the protocol never reached {mode!r}: the goto was never sent"
    assert robot.contacts == 0 and rt.mission_state == "reached"


def test_cancelled_at_speed_brakes_instead_of_tumbling() -> None:
    """Cancelling the runtime mid-motion above the stability speed ramps the wheels
    down (no tumble); the last command is still zero."""
    cfg = load_config(None, ["controller.cruise_speed_mps=0.06"])

    async def main():
        clock, world, plant, rt = _setup(cfg)
        sim = asyncio.create_task(run_world(world, clock))  # the plant outlives the runtime
        plant.inner.steps_world = False
        rt.goto(3.0, 0.0)
        task = asyncio.create_task(rt.run())
        await clock.sleep(4.0)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        await clock.sleep(1.0)
        sim.cancel()
        return world.robots["r1"], plant

    robot, plant = run_virtual(main())
    assert not robot.tumbled and abs(robot.v) < 1e-6
    assert plant.commands[-1].is_stop


def test_bad_runtime_param_changes_nothing() -> None:
    """A run-time change the protocol rejects (brake faster than an abrupt stop) or an
    infinite value raises ConfigError and leaves config and control as they were."""
    cfg = load_config()

    async def main():
        _clock, _world, _plant, rt = _setup(cfg)
        before = (rt.cfg, rt.p)
        for bad in ({"avoidance.brake_decel_mps2": 5.0},
                    {"controller.cruise_speed_mps": float("inf")},
                    {"controller.waypoint_zone_m": float("nan")}):
            with pytest.raises(ConfigError):
                rt.set_params(bad)
            assert (rt.cfg, rt.p) == before
        rt.set_params({"controller.cruise_speed_mps": 0.02})  # still works afterwards
        assert rt.p.pursuit.cruise_speed == 0.02

    run_virtual(main())


def test_detour_timeout_counts_driving_not_holding() -> None:
    """A long pause during the detour does not use up the detour's timeout: after resume
    the robot still goes to its intermediate waypoint."""
    cfg = load_config()

    st = {"paused_at": None, "resumed": False}

    def factory(rt):
        def tick(t):
            mode = rt.avoid.peek().value.mode.value
            if st["paused_at"] is None and mode == "detour":
                rt.stop()
                st["paused_at"] = t
            elif st["paused_at"] is not None and not st["resumed"] and \
                    t - st["paused_at"] > cfg.avoidance.detour_timeout_s + 2:
                rt.resume()
                st["resumed"] = True
        return tick

    robot, rt = _box_run(cfg, factory)
    assert st["paused_at"] is not None and st["resumed"], st  # the pause and resume happened
    reasons = [e.get("reason") for e in rt.events if e["type"] == "transition"]
    assert "detour timeout" not in reasons and "intermediate reached" in reasons
    assert robot.contacts == 0
