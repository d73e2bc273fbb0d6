"""Scenario runs: the real runtime against the in-process plant on the virtual clock.

This is where the whole is wired together for `virgort scenario`, `batch` and `demo`
(and for tests and benchmarks): one `Runtime` per robot, one `SimWorld` stepped once,
all on a `VirtualTimeLoop`, so a run is deterministic and far faster than real time.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pydantic import ValidationError

from virgort.config import (
    VirgoConfig,
    describe_error,
    load_config,
    parse_override,
    strict_json,
    with_overrides,
)
from virgort.errors import ConfigError, ScenarioError
from virgort.runtime.clock import LoopClock, run_virtual
from virgort.runtime.mission import MissionOutcome
from virgort.runtime.plant import Plant
from virgort.runtime.runtime import Runtime
from virgort.sim.plant import InProcessPlant, run_world
from virgort.sim.scenario import Scenario, SimSection, load_scenario
from virgort.sim.world import SimWorld

if TYPE_CHECKING:
    from virgort.record.scenario import ScenarioRecorder

SCENARIO_DIR = Path(__file__).resolve().parents[1] / "config" / "scenarios"


def shipped_scenario(name: str) -> Path:
    """Path of a scenario shipped in config/scenarios (for `demo`, tests, benches)."""
    path = SCENARIO_DIR / f"{name}.toml"
    if not path.is_file():
        raise ScenarioError(
            f"shipped scenario not found under {SCENARIO_DIR} (run from a source checkout "
            "installed with `pip install -e .`)", source=name,
        )
    return path


@dataclass
class RobotOutcome:
    robot: str
    reached_target: bool
    mission_state: MissionOutcome
    contacts: int
    min_clearance_cm: float | None
    tumbled: bool
    avoidance_events: list[dict[str, Any]]
    detections: list[dict[str, Any]]
    path_length_m: float
    final_pose: tuple[float, float, float]
    trace: list[tuple[float, float, float, float, float]] = field(repr=False)
    waypoints: list[tuple[float, float]] = field(default_factory=list)
    start: tuple[float, float] = (0.0, 0.0)
    safe_stop: str | None = None
    tasks: dict[str, Any] = field(default_factory=dict)
    right_of_way: list[dict[str, Any]] = field(default_factory=list)  # changes of duty

    @property
    def success(self) -> bool:
        return self.reached_target and self.contacts == 0 and not self.tumbled


@dataclass
class ScenarioResult:
    name: str
    robots: list[RobotOutcome]
    sim_time_s: float
    wall_time_s: float
    obstacles: list[dict[str, Any]]
    config: VirgoConfig = field(repr=False)

    @property
    def success(self) -> bool:
        return all(r.success for r in self.robots)

    @property
    def realtime_factor(self) -> float:
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else math.inf

    def summary(self) -> dict[str, Any]:
        """The JSON summary of `virgort scenario --json` (first robot at the top level,
        every robot under `robots` for multi-robot scenarios)."""
        main = self.robots[0]
        out: dict[str, Any] = {
            "scenario": self.name,
            "success": self.success,
            "reached_target": all(r.reached_target for r in self.robots),
            "contacts": sum(r.contacts for r in self.robots),
            "min_clearance_cm": _min_or_none(r.min_clearance_cm for r in self.robots),
            "tumbled": any(r.tumbled for r in self.robots),
            "avoidance_events": main.avoidance_events,
            "path_length_m": round(main.path_length_m, 4),
            "final_pose": {"x_m": round(main.final_pose[0], 4),
                           "y_m": round(main.final_pose[1], 4),
                           "heading_deg": round(math.degrees(main.final_pose[2]), 2)},
            "sim_time_s": round(self.sim_time_s, 3),
            "wall_time_s": round(self.wall_time_s, 3),
            "realtime_factor": round(self.realtime_factor, 1),
        }
        if len(self.robots) > 1:
            out["robots"] = [_robot_summary(r) for r in self.robots]
        return out


def _min_or_none(values: Any) -> float | None:
    vals = [v for v in values if v is not None]
    return min(vals) if vals else None


def _robot_summary(r: RobotOutcome) -> dict[str, Any]:
    return {
        "robot": r.robot, "reached_target": r.reached_target, "contacts": r.contacts,
        "min_clearance_cm": r.min_clearance_cm, "tumbled": r.tumbled,
        "avoidance_events": r.avoidance_events, "path_length_m": round(r.path_length_m, 4),
        "right_of_way": r.right_of_way,
    }


# `--set` keys that belong to the scenario's [sim], not to the config (`virgort scenario`
# and `batch` apply them to the scenario; elsewhere they are unknown config keys).
SCENARIO_KEYS = ("sim.duration_s",)


def split_overrides(
    scen: Scenario, overrides: list[str] | tuple[str, ...]
) -> tuple[Scenario, list[str]]:
    """Apply the `--set` texts that name a scenario key (`SCENARIO_KEYS`) to `scen`;
    return it with the other texts, which are config overrides."""
    rest: list[str] = []
    sim = scen.sim.model_dump()
    used: list[str] = []
    for text in overrides:
        path, value = parse_override(text)
        if ".".join(path) in SCENARIO_KEYS:
            sim[path[1]] = value
            used.append(text)
        else:
            rest.append(text)
    if not used:
        return scen, rest
    source = "--set " + " ".join(used)
    try:
        new = SimSection.model_validate_json(strict_json(sim), strict=True)
    except ConfigError as exc:
        raise ConfigError(exc.message, source=source, field=f"sim.{exc.field}") from exc
    except ValidationError as exc:
        msg, field = describe_error(exc)
        raise ConfigError(msg, source=source, field=f"sim.{field}") from exc
    return scen.model_copy(update={"sim": new}), rest


def scenario_config(
    scen: Scenario, *, config_file: str | None = None,
    overrides: list[str] | tuple[str, ...] = (), base: VirgoConfig | None = None,
    source: str | None = None,
) -> VirgoConfig:
    """Defaults < --config (or `base`) < the scenario's values and [set] < --set (config
    keys only: see `split_overrides`). The layout is checked against the result (its
    shell radius); errors name `source` (the scenario file)."""
    if base is None:
        base = load_config(config_file)
    cfg = scen.config(base, source=source)
    if overrides:
        cfg = with_overrides(cfg, list(overrides))
    scen.check_layout(cfg, source=source)
    return cfg


def run_scenario(
    scen: Scenario,
    cfg: VirgoConfig,
    *,
    progress: Callable[[str], None] | None = None,
    name: str | None = None,
    record: str | Path | None = None,
) -> ScenarioResult:
    """Run `scen` to its end (every mission over, or `sim.duration_s`) and report;
    `record`: also write the runtimes' own view to this MCAP file (sim time as log time;
    the run itself is the same with or without)."""
    wall0 = time.perf_counter()
    recorder: ScenarioRecorder | None = None

    async def main() -> tuple[float, SimWorld, list[tuple[str, Runtime]]]:
        nonlocal recorder
        clock = LoopClock()
        if record is not None:  # (imported here: foxglove-sdk only when recording)
            from virgort.record.scenario import ScenarioRecorder

            recorder = ScenarioRecorder(record, scen, cfg, clock)
        world = scen.build_world(cfg)
        plans = scen.plans(cfg.robot_id)
        runtimes: list[Runtime] = []
        ids: list[str] = []
        for plan in plans:
            # Each runtime under its own robot's id (its logs, status and progress say
            # which robot), and the robot's own cruise speed when several share a world.
            over: dict[str, object] = {} if plan.id == cfg.robot_id else {"robot_id": plan.id}
            if plan.cruise_speed_mps is not None and len(plans) > 1:
                over["controller"] = {"cruise_speed_mps": plan.cruise_speed_mps}
            rcfg = with_overrides(cfg, over) if over else cfg
            plant: Plant = InProcessPlant(world, plan.id, clock, steps_world=False)
            if recorder is not None:
                plant = recorder.plant(plan.id, plant)
            rt = Runtime(rcfg, plant, clock)
            if recorder is not None:
                recorder.attach(plan.id, rt)
            rt.set_waypoints([(w.x_m, w.y_m) for w in plan.waypoints])
            runtimes.append(rt)
            ids.append(plan.id)
        t0 = clock.now()
        duration = scen.sim.duration_s
        async with asyncio.TaskGroup() as tg:
            sim_task = tg.create_task(run_world(world, clock), name="sim")
            tasks = [tg.create_task(rt.run(), name=f"runtime:{rt.cfg.robot_id}")
                     for rt in runtimes]
            next_report = 10.0
            while clock.now() - t0 < duration:
                await clock.sleep(0.1)
                if recorder is not None:
                    recorder.tick()
                elapsed = clock.now() - t0
                idle = all(rt.mission_state is not MissionOutcome.ACTIVE for rt in runtimes)
                if elapsed > 1.0 and idle:
                    break
                if any(r.tumbled for r in world.robots.values()):
                    await clock.sleep(0.5)  # let the report of the fall reach the runtime
                    break
                if progress and elapsed >= next_report:
                    progress(f"  t = {elapsed:5.1f} s  " + "  ".join(
                        f"{rt.cfg.robot_id}:{rt.status()['mode']}" for rt in runtimes))
                    next_report += 10.0
            for rt in runtimes:
                rt.shutdown()
            for t in tasks:
                await t
            if recorder is not None:
                recorder.tick(force=True)
            sim_task.cancel()
        return clock.now() - t0, world, list(zip(ids, runtimes, strict=True))

    try:
        sim_time, world, runtimes = run_virtual(main())
    finally:
        if recorder is not None:
            recorder.close()
    wall = time.perf_counter() - wall0
    plans = {p.id: p for p in scen.plans(cfg.robot_id)}
    outcomes = []
    for rid, rt in runtimes:
        robot = world.robots[rid]
        plan = plans[rid]
        clearance = robot.min_clearance_m
        outcomes.append(RobotOutcome(
            robot=rid,
            reached_target=rt.mission_state is MissionOutcome.REACHED,
            mission_state=rt.mission_state,
            contacts=robot.contacts,
            min_clearance_cm=None if math.isinf(clearance) else round(clearance * 100, 3),
            tumbled=robot.tumbled,
            avoidance_events=[{k: e[k] for k in (
                "t_s", "alpha_deg", "turn", "speed_at_detection_mps", "braked",
                "x_m", "y_m", "intermediate")} for e in rt.avoidance_events],
            detections=list(rt.detections),
            path_length_m=robot.path_length_m,
            final_pose=(robot.x, robot.y, robot.yaw),
            trace=list(robot.trace),
            waypoints=[(w.x_m, w.y_m) for w in plan.waypoints],
            start=(plan.x_m, plan.y_m),
            safe_stop=rt.safe_stop,
            tasks={k: s.summary().as_dict() for k, s in rt.stats.items()},
            right_of_way=[e for e in rt.events if e["type"] == "right_of_way"],
        ))
    return ScenarioResult(
        name=name or scen.name or "scenario",
        robots=outcomes,
        sim_time_s=sim_time,
        wall_time_s=wall,
        obstacles=[ob.model_dump() for ob in scen.obstacles],
        config=cfg,
    )


def load_and_run(
    path: str | Path,
    *,
    config_file: str | None = None,
    overrides: list[str] | tuple[str, ...] = (),
    progress: Callable[[str], None] | None = None,
    record: str | Path | None = None,
) -> ScenarioResult:
    """Load, configure (`scenario_config`; `--set sim.duration_s` shortens the run) and run."""
    scen = load_scenario(path)
    scen, rest = split_overrides(scen, overrides)
    cfg = scenario_config(scen, config_file=config_file, overrides=rest, source=str(path))
    return run_scenario(scen, cfg, progress=progress, name=scen.name or Path(path).stem,
                        record=record)
