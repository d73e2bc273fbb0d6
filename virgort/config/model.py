"""`VirgoConfig`, the whole configuration, and the checks that span sections."""

from __future__ import annotations

from pydantic import Field, model_validator

from virgort.config.base import CrossFieldError, Section
from virgort.config.control import (
    AvoidanceConfig,
    ControllerConfig,
    DrivetrainConfig,
    RatesConfig,
    RightOfWayConfig,
    SafetyConfig,
)
from virgort.config.plant import CommandsConfig, SerialConfig, SimConfig, ZenohConfig
from virgort.config.robot import DetectorConfig, MagnetsConfig, RobotConfig


class VirgoConfig(Section):
    """The whole configuration."""

    robot_id: str = Field("r1", pattern=r"^[A-Za-z0-9_-]{1,32}$", description="Robot name.")
    robot: RobotConfig = RobotConfig()
    magnets: MagnetsConfig = MagnetsConfig()
    detector: DetectorConfig = DetectorConfig()
    rates: RatesConfig = RatesConfig()
    controller: ControllerConfig = ControllerConfig()
    avoidance: AvoidanceConfig = AvoidanceConfig()
    drivetrain: DrivetrainConfig = DrivetrainConfig()
    safety: SafetyConfig = SafetyConfig()
    right_of_way: RightOfWayConfig = RightOfWayConfig()
    sim: SimConfig = SimConfig()
    zenoh: ZenohConfig = ZenohConfig()
    commands: CommandsConfig = CommandsConfig()
    serial: SerialConfig = SerialConfig()

    @model_validator(mode="after")
    def _consistent(self) -> VirgoConfig:
        # Combinations no single section can check (each message names the key to fix).
        vmax = self.robot.max_wheel_speed_mps
        motors = f"the motors' {vmax:.4f} m/s (robot.motor_max_rpm, robot.wheel_diameter_m)"
        if self.controller.cruise_speed_mps > vmax:
            raise CrossFieldError(
                "controller.cruise_speed_mps",
                f"{self.controller.cruise_speed_mps} is above {motors}")
        if self.avoidance.stability_speed_mps > vmax:
            raise CrossFieldError(
                "avoidance.stability_speed_mps",
                f"{self.avoidance.stability_speed_mps} is above {motors}; at the motors' "
                "top speed the robot already never brakes")
        if self.avoidance.brake_decel_mps2 > self.drivetrain.max_decel_mps2:
            raise CrossFieldError(
                "avoidance.brake_decel_mps2",
                f"{self.avoidance.brake_decel_mps2} must not exceed drivetrain.max_decel_mps2 "
                f"({self.drivetrain.max_decel_mps2})")
        return self
