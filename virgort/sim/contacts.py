"""Contacts and non-penetration between the robots' shells, the obstacles and each other.

Called once per physics step, after every ball has moved. Each robot keeps a lower bound
on its clearance (`SimRobot._free_m`), lowered by the most anything can close in per step,
so the exact distance checks run only near something (or every `FAR_CHECK_STEPS` steps
far away, which keeps `min_clearance_m` honest to about a centimetre).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from virgort.sim.geometry import Obstacle, nearest_point
from virgort.sim.robot import SimRobot

__all__ = ["FAR_CHECK_STEPS", "NEAR_M", "resolve_contacts"]

NEAR_M = 0.02  # below this clearance every physics step checks contacts exactly
FAR_CHECK_STEPS = 10


def resolve_contacts(
    robots: Sequence[SimRobot], obstacles: Sequence[Obstacle], radius: float, shrink_m: float
) -> None:
    """Push shells of `radius` out of obstacles and apart, and record clearances and
    contact edges. `shrink_m` is how far the gap to anything may close in one step."""
    n = len(robots)
    for r in robots:
        r._free_m -= shrink_m
        r._unchecked += 1
        if r._free_m > NEAR_M and r._unchecked < FAR_CHECK_STEPS:
            continue
        r._unchecked = 0
        best = math.inf
        for ob in obstacles:
            qx, qy, d = nearest_point(ob, r.x, r.y)
            gap = d - radius
            if gap < 0.0:  # penetrating: move the shell back onto the surface
                nx, ny = r.x - qx, r.y - qy
                norm = math.hypot(nx, ny)
                if d < 0.0 or norm < 1e-12:
                    nx, ny, norm = -nx, -ny, max(norm, 1e-12)
                r.x = qx + nx / norm * radius
                r.y = qy + ny / norm * radius
            best = min(best, gap)
        if n > 1:
            for o in robots:
                if o is r:
                    continue
                dx, dy = r.x - o.x, r.y - o.y
                d = math.hypot(dx, dy)
                gap = d - 2 * radius
                if gap < 0.0:
                    push = -gap / 2 + 1e-9
                    ux, uy = (dx / d, dy / d) if d > 1e-12 else (1.0, 0.0)
                    r.x += ux * push
                    r.y += uy * push
                    o.x -= ux * push
                    o.y -= uy * push
                    o._free_m = -1.0
                best = min(best, gap)
        r._free_m = best
        r.min_clearance_m = min(r.min_clearance_m, max(best, 0.0))
        touching = best <= 1e-4
        if touching != r.contact:
            r.contact = touching
            r._status_dirty = True
            if touching:
                r.contacts += 1
