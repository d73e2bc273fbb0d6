"""Obstacle geometry of the simulated world: steel walls and boxes in the world frame (SI)
and the nearest surface point of one to a point, which contacts, clearances and the field
models all measure from. Pure functions of plain numbers; no numpy, no config.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Box", "Obstacle", "Wall", "nearest_point"]


@dataclass(frozen=True, slots=True)
class Wall:
    """A steel wall: the line through (x, y) along `yaw`. `length_m` None → infinite,
    else a segment of that length centred on (x, y)."""

    x: float
    y: float
    yaw: float
    length_m: float | None = None


@dataclass(frozen=True, slots=True)
class Box:
    """A steel cube (square footprint of side `size_m`), centred on (x, y), turned by yaw."""

    x: float
    y: float
    size_m: float
    yaw: float = 0.0


Obstacle = Wall | Box


def nearest_point(obstacle: Obstacle, px: float, py: float) -> tuple[float, float, float]:
    """Nearest surface point (qx, qy) of `obstacle` to (px, py) and the signed distance
    (negative inside a box)."""
    c, s = math.cos(obstacle.yaw), math.sin(obstacle.yaw)
    dx, dy = px - obstacle.x, py - obstacle.y
    u, w = c * dx + s * dy, -s * dx + c * dy  # point in the obstacle's own frame
    if isinstance(obstacle, Wall):
        half = math.inf if obstacle.length_m is None else obstacle.length_m / 2
        uq = min(max(u, -half), half)
        qx, qy = obstacle.x + c * uq, obstacle.y + s * uq
        return qx, qy, math.hypot(px - qx, py - qy)
    h = obstacle.size_m / 2
    if abs(u) <= h and abs(w) <= h:  # inside: push out through the nearest face
        if h - abs(u) < h - abs(w):
            uq, wq = math.copysign(h, u), w
        else:
            uq, wq = u, math.copysign(h, w)
        depth = min(h - abs(u), h - abs(w))
        return obstacle.x + c * uq - s * wq, obstacle.y + s * uq + c * wq, -depth
    uq, wq = min(max(u, -h), h), min(max(w, -h), h)
    qx, qy = obstacle.x + c * uq - s * wq, obstacle.y + s * uq + c * wq
    return qx, qy, math.hypot(px - qx, py - qy)
