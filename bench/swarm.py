"""`python -m bench.swarm [--runs N] [--robots 2,3,4] [--json FILE] [--workers W]`:
robots that meet, over randomised multi-robot scenarios (issue 13, item 5).

Families, each drawn from its own seeded stream (the same cases on every machine):
- `circle`: N robots on a circle of radius 0.40–0.50 m (random rotation, each start
  jittered by up to 3 cm), each bound for the far side (jittered likewise): every path
  crosses every other near the centre, head-on for opposite pairs;
- `crossing`: two robots whose legs cross at 30–150°, timed to reach the crossing within
  ±2 s of each other;
- `head_on`: two robots on one line in opposite directions, offset sideways by 0–4 cm;
- `overtaking`: two robots on one line in one direction, the rear one at 4 cm/s, the
  front one at 2 cm/s, 15–25 cm ahead; the rear one's goal is 15 cm beside the front's.

Each case runs twice on the virtual clock: **cooperative** (each runtime follows the
others' poses and yields by the right-of-way rule) and **magnetic** (`right_of_way.enabled
= false`: magnetic stop-turn-go alone). 3 µT noise, cruise 3 cm/s unless said. Per
(family, N, mode): runs, all-reached % (every robot at its goal, no contact), runs with
a contact, tumbles, and the minimum clearance. Figures: docs/performance.md.
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable
from typing import Any

import numpy as np

from bench.robustness import run_pool
from virgort.sim.scenario import Scenario

MODES = ("cooperative", "magnetic")
Robot = dict[str, Any]


def _robot(rid: str, x: float, y: float, goal: tuple[float, float],
           speed: float = 0.03) -> Robot:
    heading = math.degrees(math.atan2(goal[1] - y, goal[0] - x))
    return {"id": rid, "x_m": float(x), "y_m": float(y), "heading_deg": heading,
            "cruise_speed_mps": speed,
            "waypoints": [{"x_m": float(goal[0]), "y_m": float(goal[1])}]}


def circle(rng: np.random.Generator, n: int) -> list[Robot]:
    r = rng.uniform(0.40, 0.50)
    turn = rng.uniform(0, 2 * math.pi)
    out = []
    for i in range(n):
        a = turn + 2 * math.pi * i / n
        jx, jy, gx, gy = rng.uniform(-0.03, 0.03, 4)
        out.append(_robot(f"r{i + 1}", r * math.cos(a) + jx, r * math.sin(a) + jy,
                          (-r * math.cos(a) + gx, -r * math.sin(a) + gy)))
    return out


def crossing(rng: np.random.Generator, n: int) -> list[Robot]:
    angle = math.radians(rng.uniform(30, 150))
    d1 = rng.uniform(0.25, 0.35)
    d2 = d1 + rng.uniform(-0.06, 0.06)  # ±2 s at 3 cm/s
    u = (math.cos(angle), math.sin(angle))
    return [_robot("r1", -d1, 0.0, (0.35, 0.0)),
            _robot("r2", -d2 * u[0], -d2 * u[1], (0.35 * u[0], 0.35 * u[1]))]


def head_on(rng: np.random.Generator, n: int) -> list[Robot]:
    off = rng.uniform(-0.04, 0.04)
    return [_robot("r1", -0.35, 0.0, (0.35, 0.0)), _robot("r2", 0.35, off, (-0.35, off))]


def overtaking(rng: np.random.Generator, n: int) -> list[Robot]:
    gap = rng.uniform(0.15, 0.25)
    side = rng.choice([-1.0, 1.0])  # the rear robot's goal is 15 cm beside the front's
    return [_robot("r1", -0.4, 0.0, (0.6, 0.15 * side), speed=0.04),
            _robot("r2", -0.4 + gap, rng.uniform(-0.01, 0.01), (0.6, 0.0), speed=0.02)]


FAMILIES: dict[str, Callable[[np.random.Generator, int], list[Robot]]] = {
    "circle": circle, "crossing": crossing, "head_on": head_on, "overtaking": overtaking,
}


def make_case(family: str, n: int, index: int, mode: str,
              overrides: dict[str, Any] | None = None) -> Scenario:
    """The `index`-th case of (family, n), the same in both modes and on every machine;
    `overrides`: config keys set on top (the mode's `right_of_way.enabled` wins)."""
    rng = np.random.default_rng([list(FAMILIES).index(family), n, index])
    robots = FAMILIES[family](rng, n)
    seed = int(rng.integers(0, 2**31 - 1))
    return Scenario.model_validate({
        "name": f"{family}-{n}-{index}-{mode}",
        "robots": robots,
        "sim": {"seed": seed, "duration_s": 60.0 + 15.0 * len(robots), "mag_noise_ut": 3.0},
        "set": {**(overrides or {}), "right_of_way.enabled": mode == "cooperative"},
    })


def run_case(spec: tuple[str, int, int, str, dict[str, Any]]) -> dict[str, Any]:
    from virgort.harness import run_scenario, scenario_config

    family, n, index, mode, overrides = spec
    scen = make_case(family, n, index, mode, overrides)
    res = run_scenario(scen, scenario_config(scen))
    clear = [r.min_clearance_cm for r in res.robots if r.min_clearance_cm is not None]
    return {
        "family": family, "robots": len(res.robots), "index": index, "mode": mode,
        "all_reached": all(r.reached_target for r in res.robots),
        "contacts": sum(r.contacts for r in res.robots),
        "tumbled": any(r.tumbled for r in res.robots),
        "min_clearance_cm": min(clear) if clear else None,
        "yields": sum(1 for r in res.robots for e in r.right_of_way
                      if (e["duty"] or "").startswith("give_way")),
        "sim_time_s": round(res.sim_time_s, 2), "wall_s": round(res.wall_time_s, 2),
    }


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    cells: dict[tuple[str, int, str], list[dict[str, Any]]] = {}
    for row in rows:
        cells.setdefault((row["family"], row["robots"], row["mode"]), []).append(row)
    out = []
    for (fam, n, mode), rs in sorted(cells.items()):
        k = len(rs)
        clear = [r["min_clearance_cm"] for r in rs if r["min_clearance_cm"] is not None]
        out.append({
            "family": fam, "robots": n, "mode": mode, "runs": k,
            "reached_pct": round(100 * sum(r["all_reached"] and not r["contacts"]
                                           for r in rs) / k, 2),
            "runs_with_contact": sum(r["contacts"] > 0 for r in rs),
            "tumbles": sum(r["tumbled"] for r in rs),
            "min_clearance_cm": min(clear) if clear else None,
            "failed": [r["index"] for r in rs if not (r["all_reached"] and not r["contacts"])],
        })
    return out


def table(summary: list[dict[str, Any]]) -> str:
    lines = ["| family | robots | mode | runs | all reached % | runs with contact | tumbles "
             "| min clearance cm |", "|---|---|---|---|---|---|---|---|"]
    for c in summary:
        mc = "—" if c["min_clearance_cm"] is None else f"{c['min_clearance_cm']:.2f}"
        lines.append(f"| {c['family']} | {c['robots']} | {c['mode']} | {c['runs']} | "
                     f"{c['reached_pct']:.1f} | {c['runs_with_contact']} | {c['tumbles']} "
                     f"| {mc} |")
    return "\n".join(lines)


def _counts(text: str) -> list[int]:
    try:
        out = [int(w) for w in text.split(",")]
    except ValueError:
        out = []
    if not out or any(n < 2 or n > 20 for n in out):
        raise argparse.ArgumentTypeError(f"--robots: comma-separated counts 2–20, got {text!r}")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.swarm", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=20, help="cases per (family, robots)")
    ap.add_argument("--robots", type=_counts, default=[2, 3, 4, 6, 8],
                    help="robot counts for the circle family (the others have two)")
    ap.add_argument("--family", action="append", choices=list(FAMILIES), default=None)
    ap.add_argument("--mode", action="append", choices=MODES, default=None)
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--json", help="write rows and summary here (rewritten as runs finish)")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="config override for every case (repeatable)")
    ap.add_argument("--index", type=int, default=0, help="first case index")
    args = ap.parse_args(argv)
    if args.runs < 1 or args.workers < 1:
        ap.error("--runs and --workers must be ≥ 1")
    from virgort.config import parse_override
    from virgort.errors import ConfigError

    try:
        overrides = {".".join(k): v for k, v in map(parse_override, args.set)}
    except ConfigError as exc:
        ap.error(f"--set: {exc}")
    import virgort.harness  # noqa: F401  (imported before the pool forks)

    todo = [(f, n, i, m, overrides) for i in range(args.index, args.index + args.runs)
            for f in (args.family or list(FAMILIES))
            for n in (args.robots if f == "circle" else [2]) for m in (args.mode or MODES)]
    rows = run_pool(run_case, todo, args.workers, args.json, summarise, every=10)
    print(table(summarise(rows)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
