"""Differential-drive kinematics of the cart inside the ball, as pure functions.

Used by the pure-pursuit law (body speeds → wheel speeds), by the drivetrain task (rate
limits) and by the simulated plant (`forward`: wheel → body speeds; it integrates its pose
with its own midpoint rule, `virgort.sim.ball`, not `integrate_pose`). SI only.
"""

from __future__ import annotations

import math


def wrap_angle(a: float) -> float:
    """The same angle in (−π, π]."""
    w = math.remainder(a, 2.0 * math.pi)
    # remainder() returns −π for odd multiples of π; fold that onto +π so the range is
    # half-open the usual way and tests of "turn direction" see one sign only.
    return math.pi if w == -math.pi else w


def inverse(v: float, omega: float, track: float, shell_ratio: float = 1.0) -> tuple[float, float]:
    """Body speeds of the ball (v forward m/s, ω yaw rate rad/s) → wheel surface speeds
    (left, right) m/s. `shell_ratio` is the ball's speed over the wheels' (≈ 1)."""
    half = 0.5 * track * omega
    return (v - half) / shell_ratio, (v + half) / shell_ratio


def forward(
    left: float, right: float, track: float, shell_ratio: float = 1.0
) -> tuple[float, float]:
    """Wheel surface speeds (left, right) m/s → body speeds (v m/s, ω rad/s) of the ball."""
    v = 0.5 * (left + right) * shell_ratio
    omega = (right - left) / track * shell_ratio
    return v, omega


def integrate_pose(
    x: float, y: float, yaw: float, v: float, omega: float, dt: float
) -> tuple[float, float, float]:
    """Pose after moving at constant (v, ω) for dt along the exact circular arc."""
    dyaw = omega * dt
    if abs(dyaw) < 1e-9:
        # The arc formula divides by ω; below this the chord is exact to rounding.
        mid = yaw + 0.5 * dyaw
        return x + v * dt * math.cos(mid), y + v * dt * math.sin(mid), wrap_angle(yaw + dyaw)
    r = v / omega
    new_yaw = yaw + dyaw
    nx = x + r * (math.sin(new_yaw) - math.sin(yaw))
    ny = y - r * (math.cos(new_yaw) - math.cos(yaw))
    return nx, ny, wrap_angle(new_yaw)


def saturate(left: float, right: float, max_speed: float) -> tuple[float, float]:
    """Scale both wheels by one factor so neither exceeds `max_speed`: the ratio of the
    wheel speeds, hence the curvature of the path, is kept; only the speed drops."""
    peak = max(abs(left), abs(right))
    if peak <= max_speed:
        return left, right
    k = max_speed / peak
    return left * k, right * k


def slew(current: float, target: float, max_up: float, max_down: float, dt: float) -> float:
    """One wheel's speed after dt when it may gain magnitude at `max_up` (m/s²) and lose
    it at `max_down` (m/s²). A reversal first decelerates to zero, then accelerates, all
    within the same dt, so the result does not depend on how time is sliced."""
    if dt <= 0.0:
        return current
    if current == 0.0 or (current > 0.0) == (target > 0.0) or target == 0.0:
        # Same side of zero (or starting/ending at zero): one leg only.
        # Signs compared, not multiplied: a product of tiny speeds underflows to 0.
        if abs(target) >= abs(current) and (current == 0.0 or
                                            (target > 0.0) == (current > 0.0)):
            step = max_up * dt
        else:
            step = max_down * dt
        if abs(target - current) <= step:
            return target
        return current + math.copysign(step, target - current)
    # Reversal: decelerate to zero, then spend what is left of dt accelerating.
    t_zero = abs(current) / max_down
    if t_zero >= dt:
        return current - math.copysign(max_down * dt, current)
    gain = max_up * (dt - t_zero)
    return math.copysign(min(gain, abs(target)), target)
