"""Simulation speed: real-time factor on the virtual clock, runtime + plant and plant alone.

Runtime + plant is `virgort.harness.load_and_run` (what `virgort scenario` runs);
the plant alone is `run_world` on `run_virtual` with constant wheel commands, the limit
the runtime's four tasks are measured against. Scenarios: the paper's two and a
10-robot one written here (parallel lanes, a box in every other lane).
"""

from __future__ import annotations

import asyncio
import tempfile
import time
from pathlib import Path
from typing import Any

from virgort.harness import load_and_run, scenario_config, shipped_scenario
from virgort.runtime.clock import LoopClock, run_virtual
from virgort.sim.plant import run_world
from virgort.sim.scenario import load_scenario


def ten_robot_toml(n: int = 10) -> str:
    """n robots in lanes 20 cm apart driving +x for 1 m; a box in every other lane."""
    parts = ['name = "fleet10"', f'description = "{n} robots in parallel lanes"', ""]
    for i in range(n):
        y = 0.2 * i
        parts += ["[[robots]]", f'id = "r{i + 1}"', "x_m = 0.0", f"y_m = {y:.2f}",
                  "heading_deg = 0.0", "cruise_speed_mps = 0.03",
                  f"waypoints = [{{ x_m = 1.0, y_m = {y:.2f} }}]", ""]
    for i in range(0, n, 2):
        parts += ["[[obstacles]]", 'kind = "box"', "x_m = 0.5", f"y_m = {0.2 * i - 0.05:.2f}",
                  "size_m = 0.08", "yaw_deg = 0.0", ""]
    parts += ["[sim]", "seed = 3", "duration_s = 60.0", "mag_noise_ut = 3.0", ""]
    return "\n".join(parts)


def plant_alone(path: Path, duration_s: float) -> dict[str, float]:
    """Real-time factor of the world alone, every robot driving at cruise speed."""
    scen = load_scenario(path)
    cfg = scenario_config(scen)

    async def main() -> float:
        clock = LoopClock()
        world = scen.build_world(cfg)
        speeds = {p.id: p.cruise_speed_mps or cfg.controller.cruise_speed_mps
                  for p in scen.plans(cfg.robot_id)}
        t0 = clock.now()
        task = asyncio.create_task(run_world(world, clock, until=t0 + duration_s))
        # A stub drivetrain at the runtime's rate keeps the plant's watchdog fed.
        period = 1.0 / cfg.rates.drivetrain_hz
        while not task.done():
            for rid, v in speeds.items():
                world.command(rid, v, v, now=clock.now())
            await clock.sleep(period)
        await task
        return clock.now() - t0

    w0 = time.perf_counter()
    sim_s = run_virtual(main())
    wall = time.perf_counter() - w0
    return {"sim_s": sim_s, "wall_s": wall, "realtime_factor": sim_s / wall}


def run(quick: bool) -> dict[str, Any]:
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="bench-fleet10-") as tmp:
        ten = Path(tmp) / "fleet10.toml"
        ten.write_text(ten_robot_toml(10))
        cases = {"paper_right": shipped_scenario("paper_right"),
                 "paper_left": shipped_scenario("paper_left"), "fleet10": ten}
        for name, path in cases.items():
            # The first run in a process also builds the field tables and warms caches
            # (a one-time cost): report it, then the median of warm runs.
            cold = load_and_run(path)
            warm = [cold] if quick else [load_and_run(path) for _ in range(3)]
            res = sorted(warm, key=lambda r: r.realtime_factor)[len(warm) // 2]
            alone = plant_alone(Path(path), 10.0 if quick else res.sim_time_s)
            out[name] = {"runtime_plus_plant": {"sim_s": res.sim_time_s,
                                                "wall_s": res.wall_time_s,
                                                "realtime_factor": res.realtime_factor,
                                                "cold_realtime_factor": cold.realtime_factor,
                                                "success": res.success},
                         "plant_alone": alone, "robots": len(res.robots)}
            if quick:
                break  # one scenario is enough for a smoke run
    return out
