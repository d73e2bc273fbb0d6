"""A scenario run recorded (`virgort scenario --record`, `batch --record-failures`): one
`RuntimeTap` per robot on one `Recording`, the simulated time as log time, and the world
(obstacles, walls, paths, waypoints) as metadata and as the first scene."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

from virgort.record import scene
from virgort.record.tap import LogTap, RuntimeTap
from virgort.record.writer import Recording, sim_ns
from virgort.runtime.plant import Plant

if TYPE_CHECKING:
    from virgort.config import VirgoConfig
    from virgort.runtime.clock import Clock
    from virgort.runtime.runtime import Runtime
    from virgort.sim.scenario import Scenario

log = logging.getLogger("virgort.record")


def scenario_world(scen: Scenario, cfg: VirgoConfig) -> dict[str, Any]:
    """The `world` metadata of a scenario (`scene.world_of`)."""
    robots = [{"id": p.id, "start": [p.x_m, p.y_m, p.heading_deg],
               "waypoints": [[w.x_m, w.y_m] for w in p.waypoints]}
              for p in scen.plans(cfg.robot_id)]
    return scene.world_of([ob.model_dump(mode="json") for ob in scen.obstacles], robots,
                          cfg.robot.shell_radius_m)


class ScenarioRecorder:
    """Every robot of one scenario run into `path`."""

    def __init__(self, path: str | Path, scen: Scenario, cfg: VirgoConfig,
                 clock: Clock) -> None:
        self.rec = Recording(path, kind="scenario")
        self._clock = clock
        self._name = scen.name or "scenario"
        self._world = scenario_world(scen, cfg)
        self.rec.world(self._world)
        self.taps: dict[str, RuntimeTap] = {}
        self._log: LogTap | None = None

    def _now_ns(self) -> int:
        return sim_ns(self._clock.now())

    def plant(self, robot: str, plant: Plant) -> Plant:
        """`plant`, tapped: build robot's runtime with it, then `attach` the runtime."""
        tap = RuntimeTap(self.rec, robot, self._now_ns)
        self.taps[robot] = tap
        return tap.plant(plant)

    def attach(self, robot: str, rt: Runtime) -> None:
        tap = self.taps[robot]
        tap.attach(rt)
        plan = next((r for r in self._world["robots"] if r["id"] == robot), None)
        first = len(self.taps) == 1
        tap.world(self._world, plan, with_obstacles=first)
        if first:  # the process's log lines go on the first robot's log channel
            self.rec.log(robot, "INFO", f"scenario {self._name}: recording {robot}'s "
                         "runtime (simulated time)", "virgort.record", self._now_ns())
            self._log = LogTap(self.rec, robot, self._now_ns).install()

    def tick(self, *, force: bool = False) -> None:
        """Status and loop statistics at their low rate, and the queued writes (the scenario
        loop calls it every 0.1 s of simulated time)."""
        now = self._clock.now()
        for tap in self.taps.values():
            tap.sample(now, force=force)
        self.rec.flush()  # (every write the taps queued since the last tick)

    @property
    def failures(self) -> int:
        return sum(t.failures for t in self.taps.values())

    def close(self) -> None:
        if self._log is not None:
            self._log.remove()
            self._log = None
        try:
            self.rec.close()
        except Exception as exc:  # the run's result stands; the file is what is lost
            log.warning("recording %s could not be finished: %s", self.rec.path, exc)
