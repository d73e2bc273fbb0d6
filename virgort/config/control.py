"""The control sections: loop rates, pure pursuit, the avoidance protocol, the
drivetrain's command shaping and the safety layer's input ages."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from virgort.config.base import MAX_AGE_S, MAX_STEER_M, CrossFieldError, Section


class RatesConfig(Section):
    """Loop rates of the four tasks."""

    sensing_hz: float = Field(
        80.0, gt=0, le=1000,
        description="Expected magnetometer sample rate: sensing and detection run on every "
        "sample as it arrives, this is only the period the sensing task's timing statistics "
        "are measured against, Hz.",
    )
    commander_hz: float = Field(10.0, gt=0, le=1000, description="Waypoint commander, Hz.")
    controller_hz: float = Field(50.0, gt=0, le=1000, description="Trajectory controller, Hz.")
    drivetrain_hz: float = Field(100.0, gt=0, le=1000, description="Drivetrain, Hz.")


class ControllerConfig(Section):
    """Pure pursuit with the regulation that fits a ball (after Nav2 RPP)."""

    cruise_speed_mps: float = Field(
        0.03, gt=0,
        description="Forward speed while tracking, m/s (below the stability speed, so a "
        "routine stop may be abrupt, as in the paper's experiments).",
    )
    lookahead_min_m: float = Field(
        0.12, gt=0, le=MAX_STEER_M,
        description="L1, minimum look-ahead (2 × robot diameter), m.",
    )
    lookahead_max_m: float = Field(
        0.30, gt=0, le=MAX_STEER_M, description="L2, maximum look-ahead, m."
    )
    waypoint_zone_m: float = Field(
        0.02, gt=0, le=MAX_STEER_M,
        description="Radius around a waypoint inside which it counts as reached, m.",
    )
    min_turn_radius_m: float = Field(
        0.10, ge=0, le=MAX_STEER_M,
        description="Curvature regulation: slow down on arcs tighter than this, m.",
    )
    min_speed_mps: float = Field(
        0.01, ge=0, description="Floor of the regulated forward speed, m/s."
    )
    approach_dist_m: float = Field(
        0.08, ge=0, le=MAX_STEER_M,
        description="Slow down over this distance before the final waypoint, m.",
    )
    rotate_in_place_deg: float = Field(
        90.0, gt=0, le=180, description="Turn on the spot when the goal is further off, deg."
    )
    turn_wheel_speed_mps: float = Field(
        0.02, gt=0, description="Wheel speed when turning on the spot, m/s."
    )

    @model_validator(mode="after")
    def _lookahead(self) -> ControllerConfig:
        if self.lookahead_max_m < self.lookahead_min_m:
            raise CrossFieldError("lookahead_max_m", f"{self.lookahead_max_m} m must not be "
                                  f"below lookahead_min_m ({self.lookahead_min_m} m)")
        return self


class AvoidanceConfig(Section):
    """The interruptive stop-turn-go protocol."""

    enabled: bool = Field(True, description="React to detections at all.")
    stability_speed_mps: float = Field(
        0.04, gt=0,
        description="Above this speed an abrupt stop tumbles the ball: brake first (at "
        "most the motors' top speed, robot.max_wheel_speed_mps; there it never brakes), m/s.",
    )
    brake_decel_mps2: float = Field(
        0.15, gt=0, description="Deceleration used when braking from above the threshold, m/s²."
    )
    stopped_speed_mps: float = Field(
        0.002, gt=0, description="Speed under which the robot counts as stopped, m/s."
    )
    settle_s: float = Field(0.1, ge=0, description="Time to stand still before turning, s.")
    turn_deg: float = Field(90.0, gt=0, le=180, description="On-the-spot turn angle, deg.")
    turn_tolerance_deg: float = Field(3.0, gt=0, description="Turn counts as done within, deg.")
    detour_m: float = Field(
        0.12, gt=0, le=MAX_STEER_M,
        description="Distance to the intermediate waypoint (L1 in eq. 5), m.",
    )
    detour_timeout_s: float = Field(
        15.0, gt=0, description="Give up the intermediate waypoint after this long, s."
    )
    careful_s: float = Field(
        5.0, ge=0, le=60.0,
        description="After a detour, drive at 0.9 × the stability speed for this long, as "
        "during the detour, so a stop near the steel just met is abrupt; 0: only during "
        "the detour, s.",
    )
    memory_s: float = Field(
        30.0, ge=0, le=600.0,
        description="Remember where detections put steel for this long; a detour whose "
        "eq. (5) P_I would not clear steel met before is chosen to clear it; 0: eq. (5) "
        "alone, s.",
    )
    caution_ut: float = Field(
        12.0, ge=0,
        description="Before any flag: while the slow mean of |ΔB| (8 samples) is at or "
        "above this, track at the careful speed (0.9 × the stability speed) for 1 s more, "
        "so the stop that may follow is abrupt; 0: off, µT.",
    )
    zero_alpha_turn: Literal["ccw", "cw"] = Field(
        "ccw", description="Turn direction for an obstacle dead ahead (α = 0), ccw or cw."
    )


class DrivetrainConfig(Section):
    """Wheel command shaping before the motors."""

    accel_mps2: float = Field(0.2, gt=0, description="Acceleration limit per wheel, m/s².")
    max_decel_mps2: float = Field(
        2.0, gt=0, description="Deceleration of an abrupt stop (motor limit), m/s²."
    )
    shell_speed_ratio: float = Field(
        1.0, gt=0, description="Ball (shell) speed over wheel surface speed (≈ 1), ratio."
    )
    keepalive_s: float = Field(
        0.05, ge=0, lt=0.2,
        description="An unchanged wheel command is re-sent only this often (it must beat "
        "the plant's 200 ms watchdog); a changed one goes out at once; 0: every tick, s.",
    )


class SafetyConfig(Section):
    """Maximum ages of inputs; an older input leads to a controlled stop."""

    # 0.25 s: 20 magnetometer periods, 7.5 mm of travel at cruise speed; tighter ages
    # tripped on scheduling stalls of ~100 ms seen on a loaded 2-core machine.
    sensor_max_age_s: float = Field(0.25, gt=0, le=2.0, description="Magnetometer sample, s.")
    pose_max_age_s: float = Field(0.25, gt=0, le=2.0, description="Pose, s.")
    wheels_max_age_s: float = Field(
        0.25, gt=0, le=2.0, description="Controller's wheel target, s."
    )
    target_max_age_s: float = Field(
        1.0, gt=0, le=MAX_AGE_S, description="Commander's target, s."
    )
    link_max_age_s: float = Field(
        0.25, gt=0, le=2.0,
        description="A wheel command the plant over Zenoh has not acknowledged for this "
        "long makes the link stale (a slow or one-way link), s.",
    )
    startup_grace_s: float = Field(
        2.0, ge=0, le=MAX_AGE_S,
        description="Time allowed for first inputs after start (an age like the others), s.",
    )
    recover_s: float = Field(
        1.0, ge=0,
        description="After a stale-input stop, inputs must be fresh this long to resume, s.",
    )


class RightOfWayConfig(Section):
    """Robots that meet: who yields, from the neighbours' poses (docs/control.md,
    "Right of way"). Off, robots meet each other by magnetic stop-turn-go alone."""

    enabled: bool = Field(True, description="Follow the neighbours' poses and yield by the rule.")
    neighbour_max_age_s: float = Field(
        0.5, gt=0, le=5.0,
        description="A neighbour's pose older than this is unknown (left out), s.",
    )
    range_m: float = Field(0.5, gt=0, le=5.0, description="Neighbours farther are ignored, m.")
    safe_distance_m: float = Field(
        0.12, gt=0, le=1.0,
        description="A closest approach (centres) nearer than this is a conflict, m.",
    )
    horizon_s: float = Field(
        6.0, gt=0, le=60.0, description="Conflicts further ahead in time are ignored, s."
    )
