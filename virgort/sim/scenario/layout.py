"""Layout checks: a scenario whose layout can only fail (a robot starting inside an
obstacle or another robot, a waypoint no shell can reach, a taken robot id) is refused
before it runs, naming the key to fix."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from virgort.config import VirgoConfig, with_overrides
from virgort.errors import ConfigError, ScenarioError
from virgort.sim.world import Box, Wall, nearest_point

if TYPE_CHECKING:
    from virgort.sim.scenario.model import Scenario


def check_layout(scen: Scenario, cfg: VirgoConfig, *, source: str | None = None) -> None:
    """Refuse a layout that can only fail: a robot starting in (or within its shell
    radius of) an obstacle or another robot, a waypoint no shell can get to, a robot
    id that is a parked robot's; and each robot's own cruise speed must fit `cfg`
    (the run applies it over `cfg`). `cfg` is the final config: it gives the shell
    radius, the motors' limits and the single robot's id.
    """
    src = source or scen.name or "scenario"
    r = cfg.robot.shell_radius_m
    multi = bool(scen.robots)
    plans = scen.plans(cfg.robot_id)
    parked = [f"parked{i}" for i in range(sum(ob.kind == "robot" for ob in scen.obstacles))]
    for i, plan in enumerate(plans):
        if plan.id in parked:
            raise ScenarioError(
                f"robot id {plan.id!r} is taken: obstacles of kind \"robot\" are named "
                f"{', '.join(parked)}", source=src,
                field=f"robots.{i}.id" if multi else "robot_id")
    for i, plan in enumerate(plans):
        where = f"robots.{i}" if multi else "robot"
        if multi and plan.cruise_speed_mps is not None:
            try:
                with_overrides(cfg, {"controller": {"cruise_speed_mps":
                                                    plan.cruise_speed_mps}})
            except ConfigError as exc:
                raise ScenarioError(exc.message, source=src,
                                    field=f"{where}.cruise_speed_mps") from exc
        _clear(scen, plan.x_m, plan.y_m, r, src, where, "the start", "")
        wpre = f"robots.{i}.waypoints" if multi else "waypoints"
        for j, w in enumerate(plan.waypoints):
            _clear(scen, w.x_m, w.y_m, r, src, f"{wpre}.{j}", "the waypoint",
                   "; the robot cannot get there without contact")
        for k, other in enumerate(plans[:i]):
            gap = math.hypot(plan.x_m - other.x_m, plan.y_m - other.y_m)
            if gap < 2 * r:
                raise ScenarioError(
                    f"starts {gap * 100:.1f} cm from robots.{k} ({other.id!r}), closer than "
                    f"two shell radii ({2 * r * 100:.1f} cm): they start inside each other",
                    source=src, field=where)


def _clear(scen: Scenario, x: float, y: float, r: float, src: str, field: str, what: str,
           tail: str) -> None:
    """Refuse a point (`what` at `field`) closer than `r` to any obstacle of `scen`."""
    for k, ob in enumerate(scen.obstacles):
        if ob.kind == "robot":
            gap = math.hypot(x - ob.x_m, y - ob.y_m) - r
        elif ob.kind == "box":
            gap = nearest_point(Box(ob.x_m, ob.y_m, ob.size_m, math.radians(ob.yaw_deg)),
                                x, y)[2]
        else:
            gap = nearest_point(Wall(ob.x_m, ob.y_m, math.radians(ob.yaw_deg),
                                     ob.length_m), x, y)[2]
        if gap < r:
            kind = ("an infinite wall" if ob.kind == "wall" and ob.length_m is None
                    else f"a {ob.kind}")
            place = "inside" if gap < 0 else f"{gap * 100:.1f} cm from"
            raise ScenarioError(
                f"{what} ({x:g}, {y:g}) is {place} obstacles.{k} ({kind}), closer than "
                f"the shell radius ({r * 100:.1f} cm){tail}", source=src, field=field)
