"""Random variants of a scenario for batch runs: its boxes and parked robots placed at
random on the first robot's path, reachable by construction, with a fresh noise seed."""

from __future__ import annotations

import itertools
import math

import numpy as np

from virgort.errors import ScenarioError
from virgort.sim.scenario import ObstacleSpec, RobotEntry, Scenario
from virgort.sim.world import Wall, nearest_point


def _legs(plan: RobotEntry) -> list[tuple[float, float, float, float]]:
    pts = [(plan.x_m, plan.y_m)] + [(w.x_m, w.y_m) for w in plan.waypoints]
    return [(*a, *b) for a, b in itertools.pairwise(pts)]


def randomize(
    scenario: Scenario,
    rng: np.random.Generator,
    *,
    count: int | None = None,
    sector_deg: float = 60.0,
    detect_range_m: float = 0.06,
    goal_clear_m: float = 0.15,
    start_clear_m: float = 0.15,
    shell_radius_m: float = 0.03,
    tries: int = 200,
) -> Scenario:
    """A variant of `scenario` with its boxes and parked robots placed at random on the
    first robot's path, and a fresh noise seed. Walls (finite or not) stay where they are.

    Each obstacle sits on a leg of the path, its centre off the leg by at most half its
    width plus a shell radius (so the robot really meets it), and at a bearing within
    ±`sector_deg` when the robot's centre is `detect_range_m` from its surface. It stays
    `start_clear_m` from the start and `goal_clear_m` from every waypoint, and leaves room
    for a robot (two diameters) between any two obstacles, walls included, so the goal
    stays reachable. `count` obstacles (default: as many as the scenario has that can
    move, at least one box).
    """
    plan = scenario.plans()[0]
    legs = [leg for leg in _legs(plan) if math.hypot(leg[2] - leg[0], leg[3] - leg[1]) > 1e-6]
    if not legs:
        raise ScenarioError("the path has no length (every waypoint is the start): "
                            "nothing to place obstacles on", source=scenario.name or "scenario",
                            field="waypoints")
    fixed = [ob for ob in scenario.obstacles if ob.kind == "wall"]
    walls = [Wall(ob.x_m, ob.y_m, math.radians(ob.yaw_deg), ob.length_m) for ob in fixed]
    movable = [ob for ob in scenario.obstacles if ob not in fixed]
    if count is not None:
        movable = [movable[i % len(movable)] if movable else ObstacleSpec(kind="box", x_m=0,
                                                                            y_m=0)
                   for i in range(count)]
    elif not movable:
        movable = [ObstacleSpec(kind="box", x_m=0.0, y_m=0.0)]
    lengths = np.array([math.hypot(b[2] - b[0], b[3] - b[1]) for b in legs])
    goals = [(w.x_m, w.y_m) for w in plan.waypoints]
    placed: list[tuple[ObstacleSpec, float]] = []  # with a bounding radius
    for template in movable:
        half_w = _half_width(template)
        bound = _bound_radius(template)
        for _ in range(tries):
            leg = legs[int(rng.choice(len(legs), p=lengths / lengths.sum()))]
            ax, ay, bx, by = leg
            length = math.hypot(bx - ax, by - ay)
            ux, uy = (bx - ax) / length, (by - ay) / length
            s = rng.uniform(0.0, length)
            lateral = rng.uniform(-1.0, 1.0) * (half_w + shell_radius_m)
            cx, cy = ax + ux * s - uy * lateral, ay + uy * s + ux * lateral
            yaw_deg = float(rng.uniform(0.0, 90.0)) if template.kind != "robot" else float(
                rng.uniform(-180.0, 180.0))
            cand = template.model_copy(update={"x_m": float(cx), "y_m": float(cy),
                                               "yaw_deg": yaw_deg})
            if math.hypot(cx - plan.x_m, cy - plan.y_m) < bound + start_clear_m:
                continue
            if any(math.hypot(cx - gx, cy - gy) < bound + goal_clear_m for gx, gy in goals):
                continue
            if any(math.hypot(cx - o.x_m, cy - o.y_m) < bound + ob_r + 4 * shell_radius_m
                   for o, ob_r in placed):
                continue
            if any(nearest_point(w, cx, cy)[2] < bound + 4 * shell_radius_m for w in walls):
                continue
            # Bearing when the robot, coming along the leg, first gets detect_range_m close.
            back = s - (half_w + detect_range_m + shell_radius_m)
            if back < 0:
                continue
            rx, ry = ax + ux * back, ay + uy * back
            rel_x = ux * (cx - rx) + uy * (cy - ry)
            rel_y = -uy * (cx - rx) + ux * (cy - ry)
            bearing = math.degrees(math.atan2(rel_y, rel_x))
            if abs(bearing) > sector_deg:
                continue
            placed.append((cand, bound))
            break
        else:
            raise ScenarioError(f"could not place a {template.kind} after {tries} tries",
                                source=scenario.name or "scenario", field="obstacles")
    sim = scenario.sim.model_copy(update={"seed": int(rng.integers(0, 2**31 - 1))})
    return Scenario.model_validate({
        **scenario.model_dump(by_alias=True),
        "obstacles": [o.model_dump() for o in fixed] + [o.model_dump() for o, _ in placed],
        "sim": sim.model_dump(),
    })


def _half_width(ob: ObstacleSpec) -> float:
    """Half the obstacle's width across the path (boxes: worst case over yaw)."""
    if ob.kind == "box":
        return ob.size_m / 2
    if ob.kind == "wall":
        return (ob.length_m or 0.2) / 2
    return 0.03


def _bound_radius(ob: ObstacleSpec) -> float:
    """Radius of a circle around the centre that holds the whole obstacle."""
    if ob.kind == "box":
        return ob.size_m * math.sqrt(0.5)
    if ob.kind == "wall":
        return (ob.length_m or 0.2) / 2
    return 0.03
