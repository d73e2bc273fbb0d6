"""Scenario files: start poses, waypoints, obstacles and sim settings in TOML, validated by
pydantic; they configure a run (`Scenario.config`) and build its `SimWorld`. `randomize`
makes fresh, reachable variants for batch runs. Format: docs/scenarios.md.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from virgort.config import VirgoConfig, read_toml, with_overrides
from virgort.errors import ConfigError, ScenarioError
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

    seed: int | None = Field(None, description="Noise seed (sim.seed); omitted: config's.")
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

    def config(self, base: VirgoConfig) -> VirgoConfig:
        """`base` with this scenario's [sim] and [robot] values, then its [set] overrides."""
        data: dict[str, Any] = {"sim": {}}
        if self.sim.seed is not None:
            data["sim"]["seed"] = self.sim.seed
        if self.sim.mag_noise_ut is not None:
            data["sim"]["mag_noise_ut"] = self.sim.mag_noise_ut
        cruise = self.plans()[0].cruise_speed_mps
        if cruise is not None:
            data["controller"] = {"cruise_speed_mps": cruise}
        cfg = with_overrides(base, data)
        if not self.overrides:
            return cfg
        try:
            return with_overrides(cfg, _nest(self.overrides))
        except ConfigError as exc:
            raise ScenarioError(str(exc), source=self.name or "scenario",
                                field=f"set.{exc.field}" if exc.field else "set") from exc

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
    """{"detector.threshold_ut": 30} (or already nested tables) → nested dicts."""
    out: dict[str, Any] = {}
    for key, value in flat.items():
        if isinstance(value, dict):
            value = _nest(value)
        parts = key.split(".")
        node = out
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        if isinstance(value, dict) and isinstance(node.get(parts[-1]), dict):
            node[parts[-1]].update(value)
        else:
            node[parts[-1]] = value
    return out


def _describe(err: ValidationError) -> tuple[str, str | None]:
    first = err.errors()[0]
    loc = [str(p) for p in first["loc"]]
    if loc and loc[0] == "overrides":
        loc[0] = "set"
    field = ".".join(loc) or None
    more = len(err.errors()) - 1
    msg = first["msg"] + (f" (and {more} more)" if more else "")
    return msg, field


def parse_scenario(data: dict[str, Any], *, source: str = "scenario") -> Scenario:
    """Validate a scenario dict; errors name `source` and the dotted field."""
    try:
        scen = Scenario.model_validate(data)
    except ValidationError as exc:
        msg, field = _describe(exc)
        raise ScenarioError(msg, source=source, field=field) from exc
    if not scen.name:
        scen = scen.model_copy(update={"name": Path(source).stem})
    return scen


def load_scenario(path: str | Path, base: VirgoConfig | None = None) -> Scenario:
    """Read and validate a scenario file. With `base`, its [set] overrides are checked too."""
    p = Path(path)
    try:
        data = read_toml(p)
    except ConfigError as exc:
        raise ScenarioError(str(exc).removeprefix(f"{p}: "), source=str(p)) from exc
    scen = parse_scenario(data, source=str(p))
    try:
        scen.config(base or VirgoConfig())
    except ScenarioError as exc:
        raise ScenarioError(str(exc).split(": ", 2)[-1], source=str(p), field=exc.field) from exc
    return scen


# ---------------------------------------------------------------------------
# Random variants for batch runs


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
    """A variant of `scenario` with its boxes / finite walls / parked robots placed at
    random on the first robot's path, and a fresh noise seed.

    Each obstacle sits on a leg of the path, its centre off the leg by at most half its
    width plus a shell radius (so the robot really meets it), and at a bearing within
    ±`sector_deg` when the robot's centre is `detect_range_m` from its surface. It stays
    `start_clear_m` from the start and `goal_clear_m` from every waypoint, and leaves room
    for a robot (two diameters) between any two obstacles, so the goal stays reachable.
    Infinite walls are kept where they are. `count` obstacles (default: as many as the
    scenario has that can move, at least one box).
    """
    plan = scenario.plans()[0]
    legs = [leg for leg in _legs(plan) if math.hypot(leg[2] - leg[0], leg[3] - leg[1]) > 1e-6]
    if not legs:
        raise ScenarioError("the path has no length (every waypoint is the start): "
                            "nothing to place obstacles on", source=scenario.name or "scenario",
                            field="waypoints")
    fixed = [ob for ob in scenario.obstacles if ob.kind == "wall" and ob.length_m is None]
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
            if template.kind == "wall":
                # A finite wall across the leg, never along it.
                cand = cand.model_copy(update={
                    "yaw_deg": math.degrees(math.atan2(uy, ux)) + float(rng.uniform(45, 135))})
            if math.hypot(cx - plan.x_m, cy - plan.y_m) < bound + start_clear_m:
                continue
            if any(math.hypot(cx - gx, cy - gy) < bound + goal_clear_m for gx, gy in goals):
                continue
            if any(math.hypot(cx - o.x_m, cy - o.y_m) < bound + ob_r + 4 * shell_radius_m
                   for o, ob_r in placed):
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
