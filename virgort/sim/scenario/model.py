"""The scenario model: start poses, waypoints, obstacles, sim settings and [set]
overrides, validated by pydantic; a scenario configures a run (`Scenario.config`) and
builds its `SimWorld`."""

from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from virgort.config import VirgoConfig, with_overrides
from virgort.errors import ConfigError, ScenarioError
from virgort.sim.scenario import layout
from virgort.sim.world import Box, Obstacle, SimWorld, Wall


class _Model(BaseModel):
    # No NaN or infinite coordinates: they would run a scenario to nonsense, not fail it.
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Waypoint(_Model):
    """A point to visit, world frame, m."""

    x_m: float = Field(ge=-1000, le=1000, description="x, m.")
    y_m: float = Field(ge=-1000, le=1000, description="y, m.")


class RobotStart(_Model):
    """The (single) robot's start pose and cruise speed."""

    x_m: float = Field(0.0, ge=-1000, le=1000, description="Start x, m.")
    y_m: float = Field(0.0, ge=-1000, le=1000, description="Start y, m.")
    heading_deg: float = Field(0.0, description="Start heading, CCW from +x, deg.")
    cruise_speed_mps: float | None = Field(
        None, gt=0, description="controller.cruise_speed_mps for this run, m/s."
    )


class RobotEntry(RobotStart):
    """One robot of a multi-robot scenario, with its own waypoints."""

    id: str = Field(pattern=r"^[A-Za-z0-9_-]{1,32}$", description="Robot name.")
    waypoints: tuple[Waypoint, ...] = Field(min_length=1, description="Visited in order.")


class ObstacleSpec(_Model):
    """A steel box, a steel wall, or a parked robot (its magnets are a field source)."""

    kind: Literal["box", "wall", "robot"] = Field(description="Obstacle type.")
    x_m: float = Field(ge=-1000, le=1000,
                       description="Centre (box, robot) or a point on the wall, m.")
    y_m: float = Field(ge=-1000, le=1000, description="As x_m, m.")
    size_m: float = Field(0.08, gt=0, le=2.0, description="Box side, m (box only).")
    yaw_deg: float = Field(0.0, description="Box rotation / wall direction, deg.")
    length_m: float | None = Field(
        None, gt=0, description="Wall length, m (wall only; omitted: infinite)."
    )

    @model_validator(mode="after")
    def _kind_fields(self) -> ObstacleSpec:
        if self.length_m is not None and self.kind != "wall":
            raise ValueError("length_m is only for kind = \"wall\"")
        return self


class SimSection(_Model):
    """Sim settings for this scenario."""

    seed: int | None = Field(
        None, ge=0, le=2**63 - 1, description="Noise seed (sim.seed, ≥ 0); omitted: config's."
    )
    duration_s: float = Field(60.0, gt=0, le=86400, description="Run length, s.")
    mag_noise_ut: float | None = Field(None, ge=0, description="sim.mag_noise_ut, µT.")


class Scenario(_Model):
    """A whole scenario file. One robot (`[robot]` + `[[waypoints]]`) or several
    (`[[robots]]`), not both."""

    name: str = Field("", description="Short name (defaults to the file name).")
    description: str = Field("", description="What the scenario shows.")
    robot: RobotStart = Field(default_factory=RobotStart, description="Single robot start.")
    waypoints: tuple[Waypoint, ...] = Field((), description="Single robot's waypoints.")
    robots: tuple[RobotEntry, ...] = Field((), description="Multi-robot scenario.")
    obstacles: tuple[ObstacleSpec, ...] = Field((), description="Zero or more.")
    sim: SimSection = Field(default_factory=SimSection, description="Sim settings.")
    overrides: dict[str, Any] = Field(
        default_factory=dict, alias="set", description="Config overrides, `section.key = v`."
    )

    model_config = ConfigDict(
        extra="forbid", frozen=True, populate_by_name=True, allow_inf_nan=False
    )

    @model_validator(mode="after")
    def _robots(self) -> Scenario:
        if self.robots and self.waypoints:
            raise ValueError("give either [[robots]] or [[waypoints]], not both")
        if not self.robots and not self.waypoints:
            raise ValueError("no waypoints: give [[waypoints]] (or [[robots]])")
        ids = [r.id for r in self.robots]
        if len(set(ids)) != len(ids):
            raise ValueError("robot ids must be unique")
        return self

    # -- use ---------------------------------------------------------------------

    def plans(self, default_id: str = "r1") -> list[RobotEntry]:
        """Every robot to drive, single-robot files as one entry named `default_id`."""
        if self.robots:
            return list(self.robots)
        return [RobotEntry(id=default_id, waypoints=self.waypoints,
                           **self.robot.model_dump())]

    def config(self, base: VirgoConfig, *, source: str | None = None) -> VirgoConfig:
        """`base` with this scenario's [sim] and [robot] values, then its [set] overrides.
        Errors are ScenarioErrors naming `source` (default: the scenario's name) and the
        scenario's own key (`robot.cruise_speed_mps`, `set.detector.threshold_ut`)."""
        source = source or self.name or "scenario"
        data: dict[str, Any] = {"sim": {}}
        if self.sim.seed is not None:
            data["sim"]["seed"] = self.sim.seed
        if self.sim.mag_noise_ut is not None:
            data["sim"]["mag_noise_ut"] = self.sim.mag_noise_ut
        cruise = self.plans()[0].cruise_speed_mps
        if cruise is not None:
            data["controller"] = {"cruise_speed_mps": cruise}
        try:
            cfg = with_overrides(base, data)
        except ConfigError as exc:
            own = {"controller.cruise_speed_mps": ("robots.0" if self.robots else "robot")
                   + ".cruise_speed_mps"}
            raise ScenarioError(exc.message, source=source,
                                field=own.get(exc.field or "", exc.field)) from exc
        if not self.overrides:
            return cfg
        try:
            return with_overrides(cfg, _nest(self.overrides))
        except ConfigError as exc:
            raise ScenarioError(exc.message, source=source,
                                field=f"set.{exc.field}" if exc.field else "set") from exc
    def check_layout(self, cfg: VirgoConfig, *, source: str | None = None) -> None:
        """Refuse a layout that can only fail (`virgort.sim.scenario.layout`)."""
        layout.check_layout(self, cfg, source=source)

    def world_obstacles(self) -> list[Obstacle]:
        out: list[Obstacle] = []
        for ob in self.obstacles:
            if ob.kind == "box":
                out.append(Box(ob.x_m, ob.y_m, ob.size_m, math.radians(ob.yaw_deg)))
            elif ob.kind == "wall":
                out.append(Wall(ob.x_m, ob.y_m, math.radians(ob.yaw_deg), ob.length_m))
        return out

    def build_world(self, cfg: VirgoConfig, **kwargs: Any) -> SimWorld:
        """A world with this scenario's obstacles, robots at their start poses and parked
        robots (ids `parked0`, `parked1`, …). Pass `cfg` from `Scenario.config`."""
        world = SimWorld(cfg, self.world_obstacles(), cfg.sim.seed, **kwargs)
        for plan in self.plans(cfg.robot_id):
            world.add_robot(plan.id, plan.x_m, plan.y_m, math.radians(plan.heading_deg))
        parked = [ob for ob in self.obstacles if ob.kind == "robot"]
        for i, ob in enumerate(parked):
            world.add_robot(f"parked{i}", ob.x_m, ob.y_m, math.radians(ob.yaw_deg), parked=True)
        return world


def _nest(flat: dict[str, Any]) -> dict[str, Any]:
    """{"detector.threshold_ut": 30} (or already nested tables) → nested dicts. A key
    given both as a value and as a table (`detector = 5` and `"detector.x" = 1`) is a
    ConfigError naming it, in either order."""
    out: dict[str, Any] = {}
    for key, value in flat.items():
        if isinstance(value, dict):
            value = _nest(value)
        parts = key.split(".")
        node = out
        for n, p in enumerate(parts[:-1]):
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ConfigError(f"given as a value and as a section (with {key!r})",
                                  field=".".join(parts[:n + 1]))
        last = node.get(parts[-1])
        if isinstance(value, dict) and isinstance(last, dict):
            last.update(value)
        elif parts[-1] in node and (isinstance(value, dict) or isinstance(last, dict)):
            raise ConfigError(f"given as a value and as a section (with {key!r})", field=key)
        else:
            node[parts[-1]] = value
    return out
