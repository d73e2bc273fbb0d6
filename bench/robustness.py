"""`python -m bench.robustness [--runs N] [--json FILE] [--workers W] [--family F …]`:
avoidance robustness over families of randomised scenarios (issue 10).

Each family draws fresh geometries (and a fresh noise seed) from its own seeded stream,
runs the real runtime against the simulated world on the virtual clock, and counts per
(family, noise, cruise speed) cell: reached, contact, tumble and timeout rates and the
minimum clearance. Noise 3 and 10 µT; cruise 0.03 m/s (below the 0.04 m/s stability
threshold: abrupt stop) and 0.05 m/s (above it: braked stop). Figures: docs/robustness.md.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import os
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from virgort.sim.scenario import Scenario

NOISES_UT = (3.0, 10.0)
SPEEDS_MPS = (0.03, 0.05)
SHELL = 0.03


def _box(x: float, y: float, size: float, yaw_deg: float) -> dict[str, Any]:
    return {"kind": "box", "x_m": float(x), "y_m": float(y), "size_m": float(size),
            "yaw_deg": float(yaw_deg)}


def _scenario(name: str, start: tuple[float, float, float], points: list[tuple[float, float]],
              obstacles: list[dict[str, Any]], speed: float, noise: float, seed: int,
              duration: float | None = None) -> Scenario:
    x, y, heading = start
    length = sum(math.dist(a, b) for a, b in zip([(x, y), *points], points, strict=False))
    if duration is None:
        # Generous: the straight run at cruise, plus ~25 s for each possible detour.
        duration = length / speed * 1.6 + 25.0 * max(1, len(obstacles)) + 10.0
    return Scenario.model_validate({
        "name": name,
        "robot": {"x_m": x, "y_m": y, "heading_deg": heading, "cruise_speed_mps": speed},
        "waypoints": [{"x_m": float(px), "y_m": float(py)} for px, py in points],
        "obstacles": obstacles,
        "sim": {"seed": seed, "duration_s": min(duration, 600.0), "mag_noise_ut": noise},
    })


# ---------------------------------------------------------------------------
# Families: rng → (start, waypoints, obstacles)

Geometry = tuple[tuple[float, float, float], list[tuple[float, float]], list[dict[str, Any]]]


def box_near_path(rng: np.random.Generator) -> Geometry:
    """One box on a straight 0.8 m leg, centre off the leg by up to half its side plus a
    shell radius (the robot really meets it), any yaw."""
    size = rng.uniform(0.05, 0.10)
    off = rng.uniform(-1.0, 1.0) * (size / 2 + SHELL)
    return (0.0, 0.0, 0.0), [(0.8, 0.0)], [_box(rng.uniform(0.3, 0.5), off, size,
                                                rng.uniform(0, 90))]


def grazing_box(rng: np.random.Generator) -> Geometry:
    """A box whose nearest face is 0–2 cm outside or inside the shell's swept band: the
    robot would graze it."""
    size = rng.uniform(0.05, 0.10)
    yaw = rng.uniform(0, 90)
    # Half the box's extent across the leg at this yaw.
    half = size / 2 * (abs(math.cos(math.radians(yaw))) + abs(math.sin(math.radians(yaw))))
    off = (half + SHELL + rng.uniform(-0.02, 0.015)) * rng.choice([-1.0, 1.0])
    return (0.0, 0.0, 0.0), [(0.8, 0.0)], [_box(rng.uniform(0.3, 0.5), off, size, yaw)]


def two_boxes_gap(rng: np.random.Generator) -> Geometry:
    """Two boxes side by side across the leg with a 2–10 cm gap near the path (narrower
    than a shell: the robot must go round; wider: it may pass)."""
    size = rng.uniform(0.05, 0.08)
    gap = rng.uniform(0.02, 0.10)
    centre = rng.uniform(-0.04, 0.04)
    x = rng.uniform(0.35, 0.5)
    d = (gap + size) / 2
    dx = rng.uniform(-0.03, 0.03)
    return (0.0, 0.0, 0.0), [(0.9, 0.0)], [
        _box(x + dx, centre + d, size, rng.uniform(0, 90)),
        _box(x - dx, centre - d, size, rng.uniform(0, 90)),
    ]


def box_past_corner(rng: np.random.Generator) -> Geometry:
    """A corner of 45–135° at 0.4 m; a box on the second leg 8–20 cm past the corner
    (met after the turn), or beside the corner waypoint."""
    turn = math.radians(rng.uniform(45, 135)) * rng.choice([-1.0, 1.0])
    cx, cy = 0.4, 0.0
    ux, uy = math.cos(turn), math.sin(turn)
    end = (cx + 0.5 * ux, cy + 0.5 * uy)
    size = rng.uniform(0.05, 0.08)
    s = rng.uniform(0.10, 0.22)
    lat = rng.uniform(-1.0, 1.0) * (size / 2 + SHELL)
    bx, by = cx + s * ux - uy * lat, cy + s * uy + ux * lat
    return (0.0, 0.0, 0.0), [(cx, cy), end], [_box(bx, by, size, rng.uniform(0, 90))]


def wall_crossing(rng: np.random.Generator) -> Geometry:
    """A 0.3 m wall segment across the leg at 20–70° to it, its middle within 8 cm of
    the path: go round its end."""
    ang = rng.uniform(20, 70) * rng.choice([-1.0, 1.0])
    return (0.0, 0.0, 0.0), [(0.9, 0.0)], [{
        "kind": "wall", "x_m": float(rng.uniform(0.35, 0.5)),
        "y_m": float(rng.uniform(-0.08, 0.08)), "yaw_deg": float(ang), "length_m": 0.3}]


def wall_alongside(rng: np.random.Generator) -> Geometry:
    """A 0.6 m wall beside the leg, 7–12 cm from the path (shell 4–9 cm from it), at
    0–6° to it; sometimes a box on the path as well."""
    side = rng.choice([-1.0, 1.0])
    lat = rng.uniform(0.07, 0.12) * side
    ang = rng.uniform(-6, 6)
    obs: list[dict[str, Any]] = [{"kind": "wall", "x_m": 0.45, "y_m": float(lat),
                                  "yaw_deg": float(ang), "length_m": 0.6}]
    if rng.random() < 0.5:
        size = rng.uniform(0.05, 0.07)
        # A box toward the open side, so there is room to pass it.
        obs.append(_box(rng.uniform(0.35, 0.55), -side * rng.uniform(0.0, size / 2 + SHELL),
                        size, rng.uniform(0, 90)))
    return (0.0, 0.0, 0.0), [(0.9, 0.0)], obs


def multi_leg(rng: np.random.Generator) -> Geometry:
    """A random route of 2–4 legs (0.35–0.7 m each, turns up to 150°), start heading
    random, and 2–5 boxes on it placed by `virgort batch`'s rules (`randomize`)."""
    from virgort.errors import ScenarioError
    from virgort.sim.scenario import randomize

    for _ in range(50):  # a route folded on itself may leave no room: draw another
        heading = rng.uniform(-math.pi, math.pi)
        pts: list[tuple[float, float]] = []
        x, y, h = 0.0, 0.0, heading
        for i in range(int(rng.integers(2, 5))):
            if i:
                h += math.radians(rng.uniform(-150, 150))
            length = rng.uniform(0.35, 0.7)
            x, y = x + length * math.cos(h), y + length * math.sin(h)
            pts.append((x, y))
        start = (0.0, 0.0, math.degrees(heading + rng.uniform(-0.5, 0.5)))
        template = _scenario("multi_leg", start, pts, [_box(0, 0, 0.08, 0)], 0.03, 3.0, 0)
        try:
            placed = randomize(template, rng, count=int(rng.integers(2, 6)), sector_deg=90.0)
        except ScenarioError:
            continue
        return start, pts, [o.model_dump() for o in placed.obstacles]
    raise RuntimeError("multi_leg: no route with room for its boxes in 50 draws")


FAMILIES: dict[str, Callable[[np.random.Generator], Geometry]] = {
    "box_near_path": box_near_path,
    "grazing_box": grazing_box,
    "two_boxes_gap": two_boxes_gap,
    "box_past_corner": box_past_corner,
    "wall_crossing": wall_crossing,
    "wall_alongside": wall_alongside,
    "multi_leg": multi_leg,
}


def make_case(family: str, noise: float, speed: float, index: int) -> Scenario:
    """The `index`-th scenario of a cell, the same on every machine."""
    key = [list(FAMILIES).index(family), int(noise * 10), round(speed * 1000), index]
    rng = np.random.default_rng(key)
    start, pts, obs = FAMILIES[family](rng)
    seed = int(rng.integers(0, 2**31 - 1))
    return _scenario(f"{family}-{int(noise)}ut-{speed:.2f}-{index}", start, pts, obs, speed,
                     noise, seed)


def run_case(spec: tuple[str, float, float, int]) -> dict[str, Any]:
    from virgort.harness import run_scenario, scenario_config

    family, noise, speed, index = spec
    scen = make_case(family, noise, speed, index)
    cfg = scenario_config(scen)
    res = run_scenario(scen, cfg)
    r = res.robots[0]
    if r.reached_target:
        outcome = "reached"
    elif r.tumbled:
        outcome = "tumble"
    else:
        outcome = "timeout"
    return {
        "family": family, "noise_ut": noise, "speed_mps": speed, "index": index,
        "outcome": outcome, "reached": r.reached_target, "contacts": r.contacts,
        "tumbled": r.tumbled, "min_clearance_cm": r.min_clearance_cm,
        "avoidances": len(r.avoidance_events), "sim_time_s": round(res.sim_time_s, 2),
        "wall_s": round(res.wall_time_s, 2),
    }


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    cells: dict[tuple[str, float, float], list[dict[str, Any]]] = {}
    for row in rows:
        cells.setdefault((row["family"], row["noise_ut"], row["speed_mps"]), []).append(row)
    out = []
    for (fam, noise, speed), rs in cells.items():
        n = len(rs)
        clear = [r["min_clearance_cm"] for r in rs if r["min_clearance_cm"] is not None]
        out.append({
            "family": fam, "noise_ut": noise, "speed_mps": speed, "runs": n,
            "reached_pct": round(100 * sum(r["reached"] and not r["contacts"] for r in rs) / n,
                                 2),
            "contact_pct": round(100 * sum(r["contacts"] > 0 for r in rs) / n, 2),
            "tumble_pct": round(100 * sum(r["tumbled"] for r in rs) / n, 2),
            "timeout_pct": round(100 * sum(r["outcome"] == "timeout" for r in rs) / n, 2),
            "min_clearance_cm": min(clear) if clear else None,
            "failed": [r["index"] for r in rs if not (r["reached"] and not r["contacts"])],
        })
    return out


def table(summary: list[dict[str, Any]]) -> str:
    lines = ["| family | noise µT | cruise m/s | runs | reached % | contact % | tumble % "
             "| timeout % | min clearance cm |", "|---|---|---|---|---|---|---|---|---|"]
    for c in summary:
        mc = "—" if c["min_clearance_cm"] is None else f"{c['min_clearance_cm']:.2f}"
        lines.append(f"| {c['family']} | {c['noise_ut']:g} | {c['speed_mps']:.2f} | "
                     f"{c['runs']} | {c['reached_pct']:.1f} | {c['contact_pct']:.1f} | "
                     f"{c['tumble_pct']:.1f} | {c['timeout_pct']:.1f} | {mc} |")
    return "\n".join(lines)


def specs(families: list[str], runs: int, start: int = 0) -> list[tuple[str, float, float, int]]:
    # Interleaved by index, so a run cut short still has every cell.
    return [(f, n, v, i) for i in range(start, start + runs) for f in families
            for n in NOISES_UT for v in SPEEDS_MPS]


def run_pool(run: Callable[[Any], dict[str, Any]], todo: list[Any], workers: int,
             json_path: str | None, summary: Callable[[list[dict[str, Any]]], Any],
             budget_s: float | None = None, every: int = 20) -> list[dict[str, Any]]:
    """`run` over `todo` in a pool of `workers` processes (forked after the caller has
    imported the runtime); rows and `summary(rows)` rewritten to `json_path` every
    `every` rows and at the end, progress on stderr; no new runs after `budget_s`."""
    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()

    def save() -> None:
        if json_path:
            with open(json_path, "w") as fh:
                json.dump({"rows": rows, "summary": summary(rows)}, fh, indent=1)

    ctx = multiprocessing.get_context("spawn" if sys.platform == "darwin" else "fork")
    with ctx.Pool(workers, maxtasksperchild=50) as pool:
        for row in pool.imap_unordered(run, todo):
            rows.append(row)
            if len(rows) % every == 0:
                save()
                print(f"{len(rows)}/{len(todo)} runs, {time.perf_counter() - t0:.0f} s",
                      file=sys.stderr, flush=True)
            if budget_s is not None and time.perf_counter() - t0 > budget_s:
                pool.terminate()
                break
    save()
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.robustness", description=__doc__)
    ap.add_argument("--runs", type=int, default=200, help="runs per (family, noise, speed)")
    ap.add_argument("--start", type=int, default=0, help="first case index")
    ap.add_argument("--family", action="append", choices=list(FAMILIES), default=None)
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--json", help="write rows and summary here (rewritten as runs finish)")
    ap.add_argument("--budget-s", type=float, default=None,
                    help="stop starting new runs after this many wall seconds")
    args = ap.parse_args(argv)
    if args.runs < 1 or args.workers < 1:
        print("bench.robustness: --runs and --workers must be ≥ 1", file=sys.stderr)
        return 2
    # Import the whole runtime before the pool forks: every worker then runs the code
    # as it was at the start, even if the tree changes during a long run.
    import virgort.harness  # noqa: F401

    fams = args.family or list(FAMILIES)
    todo = specs(fams, args.runs, args.start)
    rows = run_pool(run_case, todo, args.workers, args.json, summarise, args.budget_s)
    print(table(summarise(rows)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
