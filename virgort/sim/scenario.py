"""Scenario files: start poses, waypoints, obstacles and sim settings in TOML, validated by
pydantic; they configure a run (`Scenario.config`) and build its `SimWorld`.
`virgort.sim.randomize` makes fresh, reachable variants for batch runs. Format:
docs/scenarios.md.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from virgort.config import (
    VirgoConfig,
    describe_error,
    read_toml,
    strict_json,
    toml_value,
    with_overrides,
)
from virgort.errors import ConfigError, ScenarioError
from virgort.sim.world import Box, Obstacle, SimWorld, Wall, nearest_point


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
        """Refuse a layout that can only fail: a robot starting in (or within its shell
        radius of) an obstacle or another robot, a waypoint no shell can get to, a robot
        id that is a parked robot's; and each robot's own cruise speed must fit `cfg`
        (the run applies it over `cfg`). `cfg` is the final config: it gives the shell
        radius, the motors' limits and the single robot's id.
        """
        src = source or self.name or "scenario"
        r = cfg.robot.shell_radius_m
        multi = bool(self.robots)
        plans = self.plans(cfg.robot_id)
        parked = [f"parked{i}" for i in range(sum(ob.kind == "robot" for ob in self.obstacles))]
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
            self._clear(plan.x_m, plan.y_m, r, src, where, "the start", "")
            wpre = f"robots.{i}.waypoints" if multi else "waypoints"
            for j, w in enumerate(plan.waypoints):
                self._clear(w.x_m, w.y_m, r, src, f"{wpre}.{j}", "the waypoint",
                            "; the robot cannot get there without contact")
            for k, other in enumerate(plans[:i]):
                gap = math.hypot(plan.x_m - other.x_m, plan.y_m - other.y_m)
                if gap < 2 * r:
                    raise ScenarioError(
                        f"starts {gap * 100:.1f} cm from robots.{k} ({other.id!r}), closer than "
                        f"two shell radii ({2 * r * 100:.1f} cm): they start inside each other",
                        source=src, field=where)

    def _clear(self, x: float, y: float, r: float, src: str, field: str, what: str,
               tail: str) -> None:
        for k, ob in enumerate(self.obstacles):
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


def _describe(err: ValidationError) -> tuple[str, str | None]:
    msg, field = describe_error(err)
    if field == "overrides" or (field or "").startswith("overrides."):
        field = "set" + field.removeprefix("overrides")  # type: ignore[union-attr]
    return msg, field


def parse_scenario(data: dict[str, Any], *, source: str = "scenario") -> Scenario:
    """Validate a scenario dict strictly (as config files: `"0.3"` is not a number);
    errors name `source` and the dotted field."""
    try:
        scen = Scenario.model_validate_json(strict_json(data), strict=True)
    except ConfigError as exc:
        raise ScenarioError(exc.message, source=source, field=exc.field) from exc
    except ValidationError as exc:
        msg, field = _describe(exc)
        raise ScenarioError(msg, source=source, field=field) from exc
    if not scen.name:
        scen = scen.model_copy(update={"name": Path(source).stem})
    return scen


def load_scenario(path: str | Path, base: VirgoConfig | None = None) -> Scenario:
    """Read and validate a scenario file: its keys, its [sim]/[robot]/[set] over `base`
    (default: the built-in config), and its layout (`Scenario.check_layout`)."""
    p = Path(path)
    try:
        data = read_toml(p)
    except ConfigError as exc:
        raise ScenarioError(exc.message, source=str(p)) from exc
    scen = parse_scenario(data, source=str(p))
    try:
        cfg = scen.config(base or VirgoConfig())
    except ScenarioError as exc:
        raise ScenarioError(exc.message, source=str(p), field=exc.field) from exc
    scen.check_layout(cfg, source=str(p))
    return scen


# ---------------------------------------------------------------------------
# Writing a scenario back as TOML (for `virgort batch --failures`)


def _flat(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flat(v, key + "."))
        else:
            out[key] = v
    return out


def scenario_to_toml(scen: Scenario, *, comments: Sequence[str] = ()) -> str:
    """`scen` as a scenario file that `load_scenario` reads back to an equal Scenario
    (checked here: a value this small writer cannot express is an error, not a wrong
    file). Unset optional keys are left out; [set] keys are written quoted and dotted."""
    lines = [f"# {c}" for c in comments]
    if scen.name:
        lines.append(f"name = {toml_value(scen.name)}")
    if scen.description:
        lines.append(f"description = {toml_value(scen.description)}")

    def table(header: str, values: dict[str, Any]) -> None:
        lines.extend(["", header])
        for k, v in values.items():
            if v is not None:
                lines.append(f"{k} = {toml_value(v)}")

    if scen.robots:
        for r in scen.robots:
            d = r.model_dump()
            wps = d.pop("waypoints")
            table("[[robots]]", d)
            lines.append("waypoints = [" + ", ".join(
                f"{{ x_m = {toml_value(w['x_m'])}, y_m = {toml_value(w['y_m'])} }}"
                for w in wps) + "]")
    else:
        table("[robot]", scen.robot.model_dump())
        for w in scen.waypoints:
            table("[[waypoints]]", w.model_dump())
    for ob in scen.obstacles:
        table("[[obstacles]]", ob.model_dump())
    table("[sim]", scen.sim.model_dump())
    if scen.overrides:
        lines.extend(["", "[set]"])
        for k, v in _flat(scen.overrides).items():
            lines.append(f"{json.dumps(k)} = {toml_value(v)}")
    text = "\n".join(lines) + "\n"
    back = parse_scenario(tomllib.loads(text), source=scen.name or "scenario")
    if back.model_dump() != scen.model_dump():
        raise ScenarioError("cannot be written as TOML faithfully", source=scen.name or None)
    return text


def reproducible_toml(scen: Scenario, cfg: VirgoConfig, *,
                      comments: Sequence[str] = ()) -> str:
    """A scenario file that runs `scen` with exactly `cfg` from the built-in defaults:
    every key where `cfg` differs from them goes into [set] (so a `--config` file,
    the scenario's own [set] and `--set` are all kept), its noise seed into [sim]."""
    ours = _flat(cfg.model_dump(mode="json"))
    defaults = _flat(VirgoConfig().model_dump(mode="json"))
    # The cruise speed always: [robot] would set it otherwise, even to a non-default.
    sets = {k: v for k, v in ours.items() if v is not None and k != "sim.seed"
            and (v != defaults.get(k) or k == "controller.cruise_speed_mps")}
    sim = scen.sim.model_copy(update={"seed": cfg.sim.seed, "mag_noise_ut": None})
    out = scen.model_copy(update={"overrides": sets, "sim": sim})
    text = scenario_to_toml(out, comments=comments)
    if parse_scenario(tomllib.loads(text)).config(VirgoConfig()) != cfg:
        raise ScenarioError("the written file would not give the same config",
                            source=scen.name or None)
    return text


# ---------------------------------------------------------------------------
# Random variants for batch runs


def __getattr__(name: str) -> Any:
    """`randomize` lives in `virgort.sim.randomize` (issue 11); importable from here too."""
    if name == "randomize":
        from virgort.sim.randomize import randomize

        return randomize
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

