"""Where the detour goes: eq. (5), the steel memory and the choice of P_I, and the
careful speed near steel (docs/control.md, "Steel memory and the choice of P_I" and
"Careful speed near steel"). Pure functions over the protocol's records, which
`virgort.control.avoidance` defines and re-exports these from.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING

from virgort.messages import Pose

if TYPE_CHECKING:
    from virgort.control.avoidance import AvoidParams, AvoidState
    from virgort.control.pure_pursuit import PursuitParams


def intermediate_waypoint(
    x: float, y: float, heading_after: float, alpha: float, dist: float
) -> tuple[float, float]:
    """Eq. (5) as read here: P_I = P_O + L1·R(α)·Y_O with Y_O the unit heading *after*
    the 90° turn. R(α)·Y_O is then perpendicular to the obstacle's bearing, on the side
    the robot turned to, so P_I is L1 away and clears the obstacle (docs/control.md)."""
    a = heading_after + alpha
    return x + dist * math.cos(a), y + dist * math.sin(a)


def careful_pursuit(params: AvoidParams) -> PursuitParams:
    """The pursuit law near steel: cruise capped below the stability speed, so that the
    next detection stops the ball abruptly (millimetres) instead of braking (v²/2a)."""
    cap = params.careful_ratio * params.stability_speed
    if params.pursuit.cruise_speed <= cap:
        return params.pursuit
    return replace(params.pursuit, cruise_speed=cap, min_speed=min(params.pursuit.min_speed, cap))


# Where a detection puts the obstacle: a disc of OBSTACLE_R whose edge is DETECT_REACH
# from the robot's centre along the bearing (the detector flags at D ≈ 4.3–6.7 cm,
# docs/detector.md; a box or wall extends behind the face it shows).
DETECT_REACH = 0.05  # m
OBSTACLE_R = 0.03  # m
# A path clears a remembered obstacle when it passes this far from the disc's centre:
# the shell (3 cm), the disc (3 cm) and 2.5 cm: a box is wider than the disc. 10 cm
# passed 4 more of 8 failing gap and channel cases, but multi_robot.toml went from 2
# contacts to 4 (other robots move on from where they were remembered).
CLEARANCE = 0.085  # m
# How far past P_I the way on toward the goal must be clear.
ONWARD = 0.2  # m
MAX_STEEL = 8


def steel_at(pose: Pose, alpha: float) -> tuple[float, float]:
    """The centre of the obstacle disc a detection at bearing α implies (world, m)."""
    a = pose.yaw + alpha
    r = DETECT_REACH + OBSTACLE_R
    return pose.x + r * math.cos(a), pose.y + r * math.sin(a)


def seg_dist(ax: float, ay: float, bx: float, by: float, px: float, py: float) -> float:
    dx, dy = bx - ax, by - ay
    n2 = dx * dx + dy * dy
    u = 0.0 if n2 == 0.0 else max(0.0, min(1.0, ((px - ax) * dx + (py - ay) * dy) / n2))
    return math.hypot(ax + u * dx - px, ay + u * dy - py)


def _shortfall(x: float, y: float, p_i: tuple[float, float], goal: tuple[float, float] | None,
               current: tuple[float, float], earlier: tuple[tuple[float, float], ...]
               ) -> float:
    """How far (m) a detour via P_I falls short of clearing the steel remembered; 0: it
    clears. The leg to P_I must pass every obstacle by CLEARANCE, or at least not come
    nearer than the robot already is (moving away is always allowed); the first ONWARD
    of the way from P_I toward the goal must pass the obstacles met before this one."""
    worst = 0.0
    onward = None
    if goal is not None and earlier:
        gd = math.hypot(goal[0] - p_i[0], goal[1] - p_i[1])
        f = min(1.0, ONWARD / gd) if gd > 0.0 else 0.0
        onward = (p_i[0] + f * (goal[0] - p_i[0]), p_i[1] + f * (goal[1] - p_i[1]))
    for c in (current, *earlier):
        need = min(CLEARANCE, math.hypot(c[0] - x, c[1] - y))
        worst = max(worst, need - seg_dist(x, y, *p_i, *c))
    if onward is not None:
        ox, oy = onward
        for c in earlier:
            worst = max(worst, CLEARANCE - seg_dist(p_i[0], p_i[1], ox, oy, c[0], c[1]))
    return worst


def choose_detour(
    pose: Pose, state: AvoidState, goal: tuple[float, float] | None, params: AvoidParams
) -> tuple[tuple[float, float], float]:
    """P_I and the heading to turn to. Eq. (5) with the turn away from α, as the paper
    has it, whenever that detour clears the steel remembered (`_shortfall`). Only when it
    does not (a second obstacle across a gap or a channel, a wall beside a box) is P_I
    searched for: directions every 30° round the robot at L1, 1.5·L1 and 2·L1; of those
    that clear, the one with the shortest way robot → P_I → goal; if none clears, the
    one that falls least short."""
    assert state.target_yaw is not None and state.alpha is not None
    p_eq5 = intermediate_waypoint(pose.x, pose.y, state.target_yaw, state.alpha,
                                  params.detour_dist)
    if len(state.steel) < 2:
        return p_eq5, state.target_yaw
    *earlier_t, current_t = state.steel
    current = (current_t[1], current_t[2])
    earlier = tuple((c[1], c[2]) for c in earlier_t)
    if _shortfall(pose.x, pose.y, p_eq5, goal, current, earlier) == 0.0:
        return p_eq5, state.target_yaw
    best: tuple[float, float, tuple[float, float]] | None = None
    for k in range(12):
        a = pose.yaw + math.radians(30.0 * k)
        for dist in (params.detour_dist, 1.5 * params.detour_dist, 2.0 * params.detour_dist):
            p = (pose.x + dist * math.cos(a), pose.y + dist * math.sin(a))
            short = _shortfall(pose.x, pose.y, p, goal, current, earlier)
            cost = dist + (math.hypot(goal[0] - p[0], goal[1] - p[1]) if goal else 0.0)
            if best is None or (short, cost) < (best[0], best[1]):
                best = (short, cost, p)
    assert best is not None
    p = best[2]
    return p, math.atan2(p[1] - pose.y, p[0] - pose.x)


def remember(steel: tuple[tuple[float, float, float], ...], t: float, point: tuple[float, float],
              params: AvoidParams) -> tuple[tuple[float, float, float], ...]:
    kept = tuple(s for s in steel if t - s[0] <= params.memory_s)
    return (*kept, (t, *point))[-MAX_STEEL:] if params.memory_s > 0.0 else ((t, *point),)
