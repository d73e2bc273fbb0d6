"""The world a recording shows: a scenario's obstacles, walls and robots' plans as the
JSON of `META_WORLD`, and as Foxglove scene entities for the 3D panel.

The world JSON keeps the scenario file's own field names and units (`x_m`, `yaw_deg`),
so a reader needs no other table: {"name", "obstacles": [ObstacleSpec fields],
"robots": [{"id", "x_m", "y_m", "heading_deg", "waypoints": [[x, y], ...]}]}.
"""

from __future__ import annotations

import math
from typing import Any

from foxglove import messages as fm

from virgort.record import channels as ch
from virgort.sim.scenario import Scenario

WALL_DRAWN_M = 4.0  # an infinite wall is drawn this long (m) each side of its point
STEEL = fm.Color(r=0.55, g=0.58, b=0.62, a=0.9)
PARKED = fm.Color(r=0.9, g=0.6, b=0.1, a=0.8)
PLAN = fm.Color(r=0.2, g=0.6, b=1.0, a=1.0)
BOX_HEIGHT_M = 0.08
ROBOT_DIAMETER_M = 0.05


def world_of(scen: Scenario, default_robot: str) -> dict[str, Any]:
    """The world JSON of `scen` (`default_robot`: the id of a single-robot scenario)."""
    robots = [{"id": p.id, "x_m": p.x_m, "y_m": p.y_m, "heading_deg": p.heading_deg,
               "waypoints": [[w.x_m, w.y_m] for w in p.waypoints]}
              for p in scen.plans(default_robot)]
    return {"name": scen.name,
            "obstacles": [ob.model_dump(mode="json") for ob in scen.obstacles],
            "robots": robots}


def _pose(x: float, y: float, z: float, yaw: float) -> fm.Pose:
    return fm.Pose(position=fm.Vector3(x=x, y=y, z=z),
                   orientation=fm.Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * yaw),
                                             w=math.cos(0.5 * yaw)))


def _obstacle(i: int, ob: dict[str, Any], ts: fm.Timestamp) -> fm.SceneEntity:
    x, y = float(ob["x_m"]), float(ob["y_m"])
    yaw = math.radians(float(ob.get("yaw_deg", 0.0)))
    kind = str(ob.get("kind"))
    if kind == "wall":
        half = 0.5 * float(ob["length_m"]) if ob.get("length_m") else WALL_DRAWN_M
        c, s = math.cos(yaw), math.sin(yaw)
        line = fm.LinePrimitive(
            type=fm.LinePrimitiveLineType.LineStrip, pose=_pose(0.0, 0.0, 0.0, 0.0),
            thickness=0.01, scale_invariant=False, color=STEEL,
            points=[fm.Point3(x=x - c * half, y=y - s * half, z=0.0),
                    fm.Point3(x=x + c * half, y=y + s * half, z=0.0)])
        return fm.SceneEntity(timestamp=ts, frame_id=ch.WORLD_FRAME, id=f"obstacle/{i}",
                              lines=[line])
    if kind == "robot":
        sphere = fm.SpherePrimitive(
            pose=_pose(x, y, 0.5 * ROBOT_DIAMETER_M, yaw), color=PARKED,
            size=fm.Vector3(x=ROBOT_DIAMETER_M, y=ROBOT_DIAMETER_M, z=ROBOT_DIAMETER_M))
        return fm.SceneEntity(timestamp=ts, frame_id=ch.WORLD_FRAME, id=f"obstacle/{i}",
                              spheres=[sphere])
    size = float(ob.get("size_m", 0.08))
    cube = fm.CubePrimitive(pose=_pose(x, y, 0.5 * BOX_HEIGHT_M, yaw), color=STEEL,
                            size=fm.Vector3(x=size, y=size, z=BOX_HEIGHT_M))
    return fm.SceneEntity(timestamp=ts, frame_id=ch.WORLD_FRAME, id=f"obstacle/{i}",
                          cubes=[cube])


def scene_of(world: dict[str, Any], robot: str, ts: fm.Timestamp) -> list[fm.SceneEntity]:
    """Scene entities for `robot`'s scene channel: every obstacle and wall, and the
    robot's planned path (start, then its waypoints) when the world has it."""
    out = [_obstacle(i, ob, ts) for i, ob in enumerate(world.get("obstacles", []))]
    for plan in world.get("robots", []):
        if plan.get("id") != robot:
            continue
        pts = [(float(plan["x_m"]), float(plan["y_m"]))]
        pts += [(float(x), float(y)) for x, y in plan.get("waypoints", [])]
        out.append(fm.SceneEntity(
            timestamp=ts, frame_id=ch.WORLD_FRAME, id="plan", lines=[fm.LinePrimitive(
                type=fm.LinePrimitiveLineType.LineStrip, pose=_pose(0.0, 0.0, 0.0, 0.0),
                thickness=0.004, scale_invariant=False, color=PLAN,
                points=[fm.Point3(x=x, y=y, z=0.0) for x, y in pts])]))
    return out
