"""The robot the mock firmware drives: one robot of the project's plant model.

`make_robot` builds a `virgort.sim.world.SimWorld` (from a scenario file, or empty) and
wraps the firmware's robot in `WorldRobot`, so the firmware sees motors in, sensors out
(magnetometer, IMU yaw, wheel odometry, tumble and contact) exactly as the sim computes them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from virgort.config import VirgoConfig, with_overrides
from virgort.errors import ScenarioError
from virgort.messages import MagSample
from virgort.sim.world import SimRobot, SimWorld

# The firmware keeps the robot's only watchdog, as on the hardware; the world's own one
# would trip a second time on the zeros the firmware already holds, so it is turned off.


class WorldRobot:
    """One robot of a SimWorld, seen as the firmware sees its hardware (SI, world truth).

    The world is stepped only through `step`, on its own fixed grid (`sim.physics_hz`)
    whatever `dt` the caller uses; every other robot stands where the scenario put it.
    """

    def __init__(self, world: SimWorld, robot_id: str) -> None:
        self.world = world
        self.robot_id = robot_id
        self.r: SimRobot = world.robots[robot_id]
        self._sample: MagSample | None = None
        self._sample_k = -1
        self._t = world.t

    def set_wheels(self, left: float, right: float) -> None:
        self.world.command(self.robot_id, left, right)

    @property
    def cmd(self) -> tuple[float, float]:
        """The wheel targets last set (what the motor driver is told)."""
        return (self.r.target_left, self.r.target_right)

    def step(self, dt: float) -> None:
        """Let `dt` of robot time pass: the world takes the whole grid steps now due."""
        self._t += dt
        self.world.advance_to(self._t)

    def _reading(self) -> MagSample:
        # IMU and MAG are read in the same firmware tick: one noisy sample serves both,
        # and a later tick draws a fresh one.
        if self._sample is None or self._sample_k != self.world.k:
            self._sample = self.world.sample_mag(self.r)
            self._sample_k = self.world.k
        return self._sample

    def mag_body(self) -> tuple[float, float, float]:
        s = self._reading()
        return (s.bx, s.by, s.bz)

    def imu(self) -> tuple[float, float, float, float]:
        s = self._reading()
        return (s.yaw, 0.0, 0.0, s.yaw_rate)

    def pose(self) -> tuple[float, float, float, float, float]:
        r = self.r
        return (r.x, r.y, r.yaw, r.v, r.omega)

    def wheel_speeds(self) -> tuple[float, float]:
        return (self.r.left, self.r.right)

    @property
    def tumbled(self) -> bool:
        return self.r.tumbled

    @property
    def contact(self) -> bool:
        return self.r.contact

    @property
    def contacts(self) -> int:
        """Rising contact edges so far (a 10 Hz status flag can miss a short touch)."""
        return self.r.contacts

    def summary(self) -> dict[str, Any]:
        """What happened to this robot (the world's own record, SI)."""
        return self.world.summary()[self.robot_id]


def world_config(cfg: VirgoConfig) -> VirgoConfig:
    """`cfg` for the world behind the firmware: the world's watchdog out of the way."""
    return with_overrides(cfg, {"sim": {"watchdog": False}})


def make_robot(cfg: VirgoConfig, scenario: str | Path | None, seed: int | None = None,
               robot_id: str | None = None) -> tuple[VirgoConfig, WorldRobot]:
    """The config in force and the firmware's robot.

    With `scenario` (a file in the format of docs/scenarios.md) the world has its
    obstacles and parked robots and the robot starts at its start pose; the scenario's
    [sim], [robot] and [set] values apply to the config. `robot_id` picks the robot of a
    multi-robot file (default: the first); the others stand still. Without a scenario the
    robot starts at the origin facing +x. `seed` (if given) replaces the noise seed.
    Raises `ScenarioError` for a bad file.
    """
    if seed is not None:
        cfg = with_overrides(cfg, {"sim": {"seed": seed}})
    if scenario is None:
        wcfg = world_config(cfg)
        world = SimWorld(wcfg, keep_trace=False)  # a firmware runs for days: no trace
        rid = robot_id or cfg.robot_id
        world.add_robot(rid, 0.0, 0.0, 0.0)
        return cfg, WorldRobot(world, rid)
    from virgort.sim.scenario import load_scenario

    if robot_id is not None:
        cfg = with_overrides(cfg, {"robot_id": robot_id})
    sc = load_scenario(scenario, cfg)
    cfg = sc.config(cfg)
    if seed is not None:  # the command line wins over the file's [sim] seed
        cfg = with_overrides(cfg, {"sim": {"seed": seed}})
    world = sc.build_world(world_config(cfg), keep_trace=False)
    ids = [p.id for p in sc.plans(cfg.robot_id)]
    if robot_id is not None and robot_id not in ids:
        raise ScenarioError(f"no robot {robot_id!r} (robots: {', '.join(ids)})",
                            source=str(scenario), field="robots")
    return cfg, WorldRobot(world, robot_id or ids[0])

