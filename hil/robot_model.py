"""The robot the mock firmware drives: the project's plant model behind one function.

`make_robot` returns the SimWorld robot when `virgort.sim.world` exists, and until then
a minimal kinematic stand-in (differential drive, motor rate limit, Earth field turned
into the body frame, noise). The firmware only sees the `RobotModel` protocol.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from virgort.config import VirgoConfig
from virgort.errors import ScenarioError


class KinematicRobot:
    """Stand-in plant: unicycle kinematics with per-wheel acceleration limits."""

    def __init__(self, cfg: VirgoConfig, start: tuple[float, float, float], seed: int):
        self.cfg = cfg
        self.x, self.y, self.yaw = start
        self.left = self.right = 0.0
        self.cmd = (0.0, 0.0)
        self._rng = np.random.default_rng(seed)
        self._earth = np.array(cfg.sim.earth_field_ut) * 1e-6
        self.v = self.omega = 0.0

    def set_wheels(self, left: float, right: float) -> None:
        self.cmd = (left, right)

    def _approach(self, cur: float, target: float, dv: float) -> float:
        return target if abs(target - cur) <= dv else cur + math.copysign(dv, target - cur)

    def step(self, dt: float) -> None:
        dv = self.cfg.sim.motor_accel_mps2 * dt
        self.left = self._approach(self.left, self.cmd[0], dv)
        self.right = self._approach(self.right, self.cmd[1], dv)
        self.v = 0.5 * (self.left + self.right)
        self.omega = (self.right - self.left) / self.cfg.robot.track_m
        mid = self.yaw + 0.5 * self.omega * dt
        self.x += self.v * math.cos(mid) * dt
        self.y += self.v * math.sin(mid) * dt
        self.yaw += self.omega * dt

    def mag_body(self) -> tuple[float, float, float]:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        ex, ey, ez = self._earth
        noise = self._rng.normal(0.0, self.cfg.sim.mag_noise_ut * 1e-6, 3)
        return (c * ex + s * ey + noise[0], -s * ex + c * ey + noise[1], ez + noise[2])

    def imu(self) -> tuple[float, float, float, float]:
        yaw = self.yaw + self._rng.normal(0.0, math.radians(self.cfg.sim.yaw_noise_deg))
        return (yaw, 0.0, 0.0, self.omega)

    def pose(self) -> tuple[float, float, float, float, float]:
        return (self.x, self.y, self.yaw, self.v, self.omega)

    def wheel_speeds(self) -> tuple[float, float]:
        return (self.left, self.right)

    @property
    def tumbled(self) -> bool:
        return False

    @property
    def contact(self) -> bool:
        return False


def scenario_start(path: str | Path | None) -> tuple[float, float, float]:
    """The robot's start pose (m, m, rad) from a scenario TOML, or the origin.

    Reads `[robot] start = [x_m, y_m, yaw_deg]` or `start_m` + `yaw_deg`, whichever the
    scenario uses; the scenario format itself belongs to `virgort.sim`.
    """
    if path is None:
        return (0.0, 0.0, 0.0)
    try:
        data: dict[str, Any] = tomllib.loads(Path(path).read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ScenarioError(f"cannot read scenario: {exc}", source=str(path)) from exc
    robot = data.get("robot", data)
    if "start" in robot:
        x, y, *rest = robot["start"]
        yaw_deg = rest[0] if rest else robot.get("yaw_deg", 0.0)
    else:
        x, y = robot.get("start_m", (0.0, 0.0))
        yaw_deg = robot.get("yaw_deg", robot.get("start_yaw_deg", 0.0))
    return (float(x), float(y), math.radians(float(yaw_deg)))


def make_robot(cfg: VirgoConfig, scenario: str | Path | None, seed: int) -> Any:
    """The robot model for the firmware (see the module docstring)."""
    # SimWorld (virgort/sim/world.py) replaces the stand-in once it lands; its adapter
    # goes here so that nothing else in hil/ changes.
    return KinematicRobot(cfg, scenario_start(scenario), seed)
