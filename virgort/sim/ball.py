"""The ball's own dynamics, as the simulated plant models them: one pure physics step.

`step_ball(state, drive, dt, params)` takes the ball's true state and what the wheels were
last told, and returns the state one step later and, if the ball fell over in that step,
a `Tumble`. In order, a step applies:

1. **Motor saturation.** Each wheel's target is clamped to ±`max_wheel_mps`, and each
   wheel's actual speed moves toward it by at most `motor_accel_mps2 · dt`.
2. **The watchdog brake.** With the watchdog on and no command for longer than
   `watchdog_s`, both targets are zero. From above the stability speed the stop is a
   brake at `watchdog_decel_mps2` (a careful firmware does not tumble its own ball);
   below it the wheels stop as fast as the motors allow.
3. **The tumble law** (the paper's stability threshold, as the plant models it): a ball
   moving faster than `tumble_speed_mps` that loses speed faster than
   `tumble_decel_mps2` falls over. It then lies still, wheels and all, for good.
4. **Pose integration.** Body speeds from the wheels (`control.kinematics.forward`), then
   the pose by the midpoint rule: heading at mid-step, yaw kept in [−π, π].

The controller's belief about the stability speed (`avoidance.stability_speed_mps`) is
separate from this truth on purpose; the config documents both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from virgort.config import VirgoConfig
from virgort.control.kinematics import forward

__all__ = ["BallParams", "BallState", "Drive", "Tumble", "step_ball"]


@dataclass(frozen=True, slots=True)
class BallParams:
    """The plant's limits and laws, SI (see `from_config` for the config keys)."""

    track_m: float
    max_wheel_mps: float
    motor_accel_mps2: float
    watchdog: bool
    watchdog_s: float
    watchdog_decel_mps2: float
    tumble_speed_mps: float
    tumble_decel_mps2: float

    @classmethod
    def from_config(cls, cfg: VirgoConfig) -> BallParams:
        """`robot.track_m`, `robot.max_wheel_speed_mps` and the `sim` section's motor,
        watchdog and tumble keys."""
        sim = cfg.sim
        return cls(
            track_m=cfg.robot.track_m,
            max_wheel_mps=cfg.robot.max_wheel_speed_mps,
            motor_accel_mps2=sim.motor_accel_mps2,
            watchdog=sim.watchdog,
            watchdog_s=sim.watchdog_s,
            watchdog_decel_mps2=sim.watchdog_decel_mps2,
            tumble_speed_mps=sim.tumble_speed_mps,
            tumble_decel_mps2=sim.tumble_decel_mps2,
        )


class BallState(NamedTuple):
    """The ball's true state: pose (m, rad), actual wheel surface speeds (m/s), body speeds
    (m/s, rad/s), whether the watchdog holds the wheels, and whether it has tumbled.

    (A NamedTuple, as immutable as a frozen dataclass: it is built twice per robot per
    physics step, and a frozen dataclass cost ~3 µs a build against ~0.5 µs — 7 % of a
    scenario run.)"""

    x: float
    y: float
    yaw: float
    left: float = 0.0
    right: float = 0.0
    v: float = 0.0
    omega: float = 0.0
    watchdog_stopped: bool = False
    tumbled: bool = False


class Drive(NamedTuple):
    """What the wheels were last told: target surface speeds (m/s), how long ago (s;
    infinite before the first command) and whether any command has come at all (the
    watchdog reports a stop only once there was something to stop)."""

    left: float
    right: float
    age_s: float
    commanded: bool


@dataclass(frozen=True, slots=True)
class Tumble:
    """The ball fell over: its speed just before (m/s) and the deceleration (m/s²)."""

    speed_mps: float
    decel_mps2: float


def step_ball(
    state: BallState, drive: Drive, dt: float, params: BallParams
) -> tuple[BallState, Tumble | None]:
    """The ball `dt` seconds later (module docstring), and the tumble if it fell."""
    if state.tumbled:
        return state._replace(left=0.0, right=0.0, v=0.0, omega=0.0), None
    stale = params.watchdog and drive.age_s > params.watchdog_s
    stopped = stale if drive.commanded else state.watchdog_stopped
    if stale:
        tl = tr = 0.0
    else:
        lim = params.max_wheel_mps
        tl = min(max(drive.left, -lim), lim)
        tr = min(max(drive.right, -lim), lim)
    step = params.motor_accel_mps2 * dt
    if stale and abs(state.v) > params.tumble_speed_mps:
        step = min(step, params.watchdog_decel_mps2 * dt)
    left = state.left + min(max(tl - state.left, -step), step)
    right = state.right + min(max(tr - state.right, -step), step)
    v, omega = forward(left, right, params.track_m)
    decel = (abs(state.v) - abs(v)) / dt
    if decel > params.tumble_decel_mps2 and abs(state.v) > params.tumble_speed_mps:
        fallen = BallState(state.x, state.y, state.yaw, watchdog_stopped=stopped, tumbled=True)
        return fallen, Tumble(abs(state.v), decel)
    if v == 0.0 and omega == 0.0:
        return BallState(state.x, state.y, state.yaw, left, right, v, omega, stopped), None
    mid = state.yaw + 0.5 * omega * dt
    x = state.x + v * math.cos(mid) * dt
    y = state.y + v * math.sin(mid) * dt
    yaw = math.remainder(state.yaw + omega * dt, math.tau)
    return BallState(x, y, yaw, left, right, v, omega, stopped), None
