"""Pure pursuit toward one waypoint (paper §2.3, Fig. 7) with Nav2-style regulation.

The trajectory controller task calls `pursue` every cycle with the latest pose; the
curvature is recomputed from scratch each time, so drift never accumulates. Pure: plain
numbers in, a frozen `PursuitOutput` out; no clock, no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from virgort.control.kinematics import forward, saturate, wrap_angle
from virgort.errors import ConfigError
from virgort.messages import Pose

if TYPE_CHECKING:  # sections are read by attribute: the law never imports pydantic
    from virgort.config import ControllerConfig, DrivetrainConfig, RobotConfig


@dataclass(frozen=True, slots=True)
class PursuitParams:
    """Everything the law needs, SI. Built by `from_config` from sections pydantic has
    validated; constructed by hand (tests, tools), the values are taken as given."""

    lookahead_min: float = 0.12  # L1, m
    lookahead_max: float = 0.30  # L2, m
    waypoint_zone: float = 0.02  # m
    cruise_speed: float = 0.05  # m/s
    max_wheel_speed: float = 0.0623  # m/s
    track: float = 0.030  # m
    min_turn_radius: float = 0.10  # m; 0 disables curvature regulation
    min_speed: float = 0.01  # m/s
    approach_dist: float = 0.08  # m; 0 disables the final approach ramp
    rotate_in_place: float = math.pi / 2  # rad
    turn_wheel_speed: float = 0.02  # m/s
    shell_ratio: float = 1.0  # ball speed / wheel surface speed

    def __post_init__(self) -> None:
        # The config sections check every range and L2 ≥ L1; they do not check this.
        if self.min_speed > self.cruise_speed:
            raise ConfigError("above cruise_speed", source="pursuit", field="min_speed")

    @classmethod
    def from_config(
        cls, ctl: ControllerConfig, robot: RobotConfig, drive: DrivetrainConfig | None = None
    ) -> PursuitParams:
        return cls(
            lookahead_min=ctl.lookahead_min_m,
            lookahead_max=ctl.lookahead_max_m,
            waypoint_zone=ctl.waypoint_zone_m,
            cruise_speed=ctl.cruise_speed_mps,
            max_wheel_speed=robot.max_wheel_speed_mps,
            track=robot.track_m,
            min_turn_radius=ctl.min_turn_radius_m,
            min_speed=ctl.min_speed_mps,
            approach_dist=ctl.approach_dist_m,
            rotate_in_place=math.radians(ctl.rotate_in_place_deg),
            turn_wheel_speed=min(ctl.turn_wheel_speed_mps, robot.max_wheel_speed_mps),
            shell_ratio=drive.shell_speed_ratio if drive is not None else 1.0,
        )


@dataclass(frozen=True, slots=True)
class PursuitOutput:
    """Wheel surface speeds (m/s) and what they mean. `curvature` is the law's κ (1/m)
    even while rotating on the spot, so a log shows why the robot chose to rotate."""

    left: float
    right: float
    v: float
    omega: float
    curvature: float
    reached: bool
    rotating: bool


def lookahead(distance: float, l1: float, l2: float) -> float:
    """The paper's look-ahead: the distance to the target, clamped to [L1, L2]."""
    return min(max(distance, l1), l2)


def bearing(x: float, y: float, yaw: float, tx: float, ty: float) -> float:
    """Angle θ of the target seen from the robot, relative to its heading (CCW +), rad."""
    return wrap_angle(math.atan2(ty - y, tx - x) - yaw)


def curvature(theta: float, look: float) -> float:
    """κ = 2·sin θ / L (1/m): the circle through the robot, tangent to its heading, that
    passes through the point at distance L and bearing θ. Positive curves left."""
    return 2.0 * math.sin(theta) / look


def regulated_speed(
    kappa: float,
    cruise: float,
    min_turn_radius: float,
    min_speed: float,
    remaining: float = math.inf,
    approach_dist: float = 0.0,
) -> float:
    """Forward speed (m/s): cruise, scaled down on arcs tighter than `min_turn_radius`
    (by radius / min radius) and over the last `approach_dist` before a final waypoint
    (by remaining / approach_dist), never below `min_speed` (so it still arrives)."""
    v = cruise
    radius = 1.0 / abs(kappa) if kappa != 0.0 else math.inf
    if radius < min_turn_radius:
        v *= radius / min_turn_radius
    if approach_dist > 0.0 and remaining < approach_dist:
        v *= remaining / approach_dist
    return max(v, min_speed)


def wheel_speeds(v: float, kappa: float, track: float, max_wheel: float) -> tuple[float, float]:
    """Wheel surface speeds (left, right) for forward speed v on curvature κ, scaled
    together if one wheel would exceed `max_wheel` (the curvature is kept)."""
    half = 0.5 * track * kappa
    return saturate(v * (1.0 - half), v * (1.0 + half), max_wheel)


def arc_miss(distance: float, theta: float, look: float) -> float:
    """How far (m) the pure-pursuit arc for look-ahead L passes from a target at
    `distance` < L and bearing θ. The arc goes through the point at distance L, so a
    nearer target lies inside the circle and is missed by R − √(R² − d(L − d))."""
    s = abs(math.sin(theta))
    if s == 0.0 or distance >= look:
        return 0.0
    r = look / (2.0 * s)
    return r - math.sqrt(max(r * r - distance * (look - distance), 0.0))


def spin(direction: float, speed: float, track: float) -> tuple[float, float, float]:
    """Wheel speeds (left, right) and yaw rate for a turn on the spot; direction > 0 is
    counter-clockwise."""
    s = math.copysign(speed, direction)
    return -s, s, 2.0 * s / track


def pursue(
    pose: Pose, target: tuple[float, float], params: PursuitParams, final: bool = True
) -> PursuitOutput:
    """One cycle of the law toward `target` (x, y in m). `final` enables the slow
    approach; every waypoint has a zone inside which the robot stops (`reached`)."""
    tx, ty = target
    dist = math.hypot(tx - pose.x, ty - pose.y)
    theta = bearing(pose.x, pose.y, pose.yaw, tx, ty)
    look = lookahead(dist, params.lookahead_min, params.lookahead_max)
    kappa = curvature(theta, look)
    if dist <= params.waypoint_zone:
        return PursuitOutput(0.0, 0.0, 0.0, 0.0, kappa, reached=True, rotating=False)
    # A target behind would otherwise give a wide loop (κ ≤ 2/L), and one nearer than L1
    # off to the side lies inside the L1 arc, which then orbits it for ever. A ball
    # turns on the spot at no cost, so in both cases face the target first.
    behind = abs(theta) > params.rotate_in_place
    if behind or arc_miss(dist, theta, look) > 0.5 * params.waypoint_zone:
        speed = min(params.turn_wheel_speed, params.max_wheel_speed)
        left, right, omega = spin(theta, speed, params.track)
        omega *= params.shell_ratio
        return PursuitOutput(left, right, 0.0, omega, kappa, reached=False, rotating=True)
    v = regulated_speed(
        kappa,
        params.cruise_speed,
        params.min_turn_radius,
        params.min_speed,
        remaining=dist if final else math.inf,
        approach_dist=params.approach_dist,
    )
    # κ is geometry, so the shell ratio scales both wheels alike.
    left, right = wheel_speeds(v / params.shell_ratio, kappa, params.track, params.max_wheel_speed)
    v_out, omega = forward(left, right, params.track, params.shell_ratio)
    return PursuitOutput(left, right, v_out, omega, kappa, reached=False, rotating=False)
