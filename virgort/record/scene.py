"""The world as Foxglove `SceneEntity`s, for the 3D panel: obstacles (boxes, walls,
parked robots), each robot's path and waypoints, and the detection points and
intermediate waypoints P_I as they happen. Plain JSON in (the `world` metadata of a
recording, `world_of` below), entities out; positions in the world frame, m."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from foxglove import messages as fm

from virgort.record.channels import WORLD_FRAME

INFINITE_WALL_M = 10.0  # how long an infinite wall is drawn
WALL_THICKNESS_M = 0.005
WALL_HEIGHT_M = 0.1
MARK_M = 0.02  # the diameter of a waypoint, detection point or P_I marker

STEEL = fm.Color(r=0.55, g=0.57, b=0.6, a=0.9)
PARKED = fm.Color(r=0.3, g=0.5, b=0.9, a=0.8)
PATH = fm.Color(r=0.2, g=0.7, b=0.3, a=1.0)
WAYPOINT = fm.Color(r=0.2, g=0.7, b=0.3, a=1.0)
DETECTION = fm.Color(r=0.9, g=0.15, b=0.1, a=1.0)
INTERMEDIATE = fm.Color(r=1.0, g=0.7, b=0.0, a=1.0)


def world_of(obstacles: Sequence[Mapping[str, Any]], robots: Sequence[Mapping[str, Any]],
             shell_radius_m: float) -> dict[str, Any]:
    """The `world` metadata record: obstacles as the scenario gives them (`kind`, `x_m`,
    `y_m`, `size_m`, `yaw_deg`, `length_m`), each robot's `id`, `start` [x, y, heading°]
    and `waypoints` [[x, y], ...], and the shell radius (a parked robot's size)."""
    return {"obstacles": [dict(o) for o in obstacles], "robots": [dict(r) for r in robots],
            "shell_radius_m": shell_radius_m}


def _ts(log_ns: int) -> fm.Timestamp:
    return fm.Timestamp(log_ns // 1_000_000_000, log_ns % 1_000_000_000)


def _pose(x: float, y: float, z: float = 0.0, yaw: float = 0.0) -> fm.Pose:
    return fm.Pose(position=fm.Vector3(x=x, y=y, z=z),
                   orientation=fm.Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * yaw),
                                             w=math.cos(0.5 * yaw)))


def _entity(eid: str, log_ns: int, **prims: Any) -> fm.SceneEntity:
    return fm.SceneEntity(timestamp=_ts(log_ns), frame_id=WORLD_FRAME, id=eid,
                          frame_locked=True, **prims)


def _mark(x: float, y: float, color: fm.Color) -> fm.SpherePrimitive:
    return fm.SpherePrimitive(pose=_pose(x, y, MARK_M / 2),
                              size=fm.Vector3(x=MARK_M, y=MARK_M, z=MARK_M), color=color)


def obstacles(world: Mapping[str, Any], log_ns: int) -> list[fm.SceneEntity]:
    """One entity per obstacle: a steel cube, a thin steel plate, or a parked robot's ball."""
    out = []
    shell = float(world.get("shell_radius_m", 0.03))
    for i, ob in enumerate(world.get("obstacles", ())):
        x, y, yaw = float(ob["x_m"]), float(ob["y_m"]), math.radians(ob.get("yaw_deg", 0.0))
        if ob["kind"] == "box":
            s = float(ob.get("size_m", 0.08))
            out.append(_entity(f"obstacle{i}", log_ns, cubes=[fm.CubePrimitive(
                pose=_pose(x, y, s / 2, yaw), size=fm.Vector3(x=s, y=s, z=s), color=STEEL)]))
        elif ob["kind"] == "wall":
            length = ob.get("length_m") or INFINITE_WALL_M
            out.append(_entity(f"obstacle{i}", log_ns, cubes=[fm.CubePrimitive(
                pose=_pose(x, y, WALL_HEIGHT_M / 2, yaw),
                size=fm.Vector3(x=float(length), y=WALL_THICKNESS_M, z=WALL_HEIGHT_M),
                color=STEEL)]))
        else:  # a parked robot
            d = 2 * shell
            out.append(_entity(f"obstacle{i}", log_ns, spheres=[fm.SpherePrimitive(
                pose=_pose(x, y, shell), size=fm.Vector3(x=d, y=d, z=d), color=PARKED)]))
    return out


def path(robot: Mapping[str, Any], log_ns: int) -> list[fm.SceneEntity]:
    """The robot's planned path (start, then its waypoints) and a marker per waypoint."""
    start = robot.get("start", (0.0, 0.0, 0.0))
    points = [(float(start[0]), float(start[1]))] + [
        (float(w[0]), float(w[1])) for w in robot.get("waypoints", ())]
    line = fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, thickness=0.004,
                            points=[fm.Point3(x=x, y=y, z=0.001) for x, y in points],
                            color=PATH)
    return [_entity("path", log_ns, lines=[line]),
            _entity("waypoints", log_ns, spheres=[_mark(x, y, WAYPOINT) for x, y in points[1:]])]


def detection_point(n: int, x: float, y: float, log_ns: int) -> fm.SceneEntity:
    """Where the robot was when its obstacle flag rose (the n-th time)."""
    return _entity(f"detection{n}", log_ns, spheres=[_mark(x, y, DETECTION)])


def intermediate(n: int, x: float, y: float, log_ns: int) -> fm.SceneEntity:
    """The n-th intermediate waypoint P_I of the stop-turn-go protocol."""
    return _entity(f"intermediate{n}", log_ns, spheres=[_mark(x, y, INTERMEDIATE)])
