"""Scenario files: parsing, errors naming file and field, config application, randomize."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from virgort.config import VirgoConfig
from virgort.errors import ScenarioError
from virgort.sim.scenario import load_scenario, parse_scenario, randomize
from virgort.sim.world import Box, nearest_point

SHIPPED = sorted((Path(__file__).parent.parent / "config" / "scenarios").glob("*.toml"))

GOOD = """
[robot]
x_m = 0.0
y_m = 0.0
heading_deg = 0.0
cruise_speed_mps = 0.05
[[waypoints]]
x_m = 0.8
y_m = 0.0
[[obstacles]]
kind = "box"
x_m = 0.4
y_m = -0.03
size_m = 0.08
[sim]
seed = 9
duration_s = 30.0
mag_noise_ut = 2.0
"""


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


def test_shipped_scenarios_load_and_build():
    """Every file in config/scenarios loads, configures and builds a world."""
    names = {p.stem for p in SHIPPED}
    assert {"paper_right", "paper_left", "wall", "no_obstacle", "several_obstacles",
            "fast_approach", "multi_robot"} <= names
    for path in SHIPPED:
        scen = load_scenario(path)
        cfg = scen.config(VirgoConfig())
        world = scen.build_world(cfg)
        assert len([r for r in world.robots.values() if not r.parked]) == len(scen.plans())


def test_paper_scenarios_put_the_box_on_the_stated_side():
    """paper_right has the cube right of the path (y < 0), paper_left mirrors it."""
    by_name = {p.stem: load_scenario(p) for p in SHIPPED}
    assert by_name["paper_right"].obstacles[0].y_m < 0 < by_name["paper_left"].obstacles[0].y_m
    fast = by_name["fast_approach"].config(VirgoConfig())
    assert fast.controller.cruise_speed_mps > fast.avoidance.stability_speed_mps


def test_config_applies_sim_robot_and_set(tmp_path):
    """[sim], [robot].cruise_speed_mps and [set] land in the config ([set] last)."""
    text = GOOD + '[set]\n"detector.threshold_ut" = 30.0\ncontroller.lookahead_max_m = 0.4\n'
    scen = load_scenario(write(tmp_path, text))
    cfg = scen.config(VirgoConfig())
    assert cfg.sim.seed == 9 and cfg.sim.mag_noise_ut == 2.0
    assert cfg.controller.cruise_speed_mps == 0.05
    assert cfg.detector.threshold_ut == 30.0 and cfg.controller.lookahead_max_m == 0.4
    assert scen.name == "s" and scen.sim.duration_s == 30.0


def test_build_world_places_robot_and_obstacles(tmp_path):
    """The world gets the start pose (heading in rad) and the box in SI."""
    text = GOOD.replace("heading_deg = 0.0", "heading_deg = 90.0")
    scen = load_scenario(write(tmp_path, text))
    world = scen.build_world(scen.config(VirgoConfig()))
    r = world.robots["r1"]
    assert r.yaw == pytest.approx(math.pi / 2)
    assert world.obstacles == [Box(0.4, -0.03, 0.08, 0.0)]


BAD = [
    (GOOD.replace("size_m = 0.08", "size_m = 0.0"), "obstacles.0.size_m",
     "greater than 0"),
    (GOOD.replace('kind = "box"', 'kind = "cone"'), "obstacles.0.kind", "box"),
    (GOOD.replace("x_m = 0.8\n", ""), "waypoints.0.x_m", "required"),
    (GOOD.replace("cruise_speed_mps = 0.05", "cruise_speed_mps = -1"),
     "robot.cruise_speed_mps", "greater than 0"),
    (GOOD.replace("duration_s = 30.0", "duration_s = \"long\""), "sim.duration_s",
     "number"),
    (GOOD + "[extra]\nx = 1\n", "extra", "not permitted"),
    (GOOD.replace("heading_deg = 0.0", "heading = 0.0"), "robot.heading", "not permitted"),
    (GOOD.replace('size_m = 0.08', 'size_m = 0.08\nlength_m = 0.2'), "obstacles.0",
     "only for kind"),
    (GOOD + '[set]\n"detector.threshold_ut" = -5.0\n', "set.detector.threshold_ut",
     "greater than 0"),
    (GOOD + '[set]\n"detector.no_such_key" = 1\n', "set.detector.no_such_key",
     "not permitted"),
    ("[robot]\nx_m = 0.0\n", None, "no waypoints"),
    ("[robot\nx_m = 0\n", None, "not valid TOML"),
]


@pytest.mark.parametrize(("text", "field", "words"), BAD)
def test_bad_scenario_names_file_and_field(tmp_path, text, field, words):
    """A bad file raises ScenarioError naming the file, the dotted field and the problem."""
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    err = info.value
    assert str(path) in str(err)
    if field is not None:
        assert err.field == field
        assert f"{field}: " in str(err)
    assert words in str(err)


def test_missing_file_is_a_scenario_error(tmp_path):
    """A missing file is a ScenarioError naming the file."""
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario(tmp_path / "nope.toml")


def test_multi_robot_and_single_robot_are_exclusive():
    """[[robots]] and [[waypoints]] together are rejected; robot ids must be unique."""
    wp = [{"x_m": 1.0, "y_m": 0.0}]
    with pytest.raises(ScenarioError, match="not both"):
        parse_scenario({"waypoints": wp, "robots": [{"id": "a", "waypoints": wp}]})
    with pytest.raises(ScenarioError, match="unique"):
        parse_scenario({"robots": [{"id": "a", "waypoints": wp}, {"id": "a", "waypoints": wp}]})


def check_variant(base, variant, sector_deg: float = 60.0) -> None:
    plan = variant.plans()[0]
    assert (plan.x_m, plan.y_m, plan.waypoints) == (base.plans()[0].x_m, base.plans()[0].y_m,
                                                   base.plans()[0].waypoints)
    world = variant.build_world(variant.config(VirgoConfig()))
    pts = [(plan.x_m, plan.y_m)] + [(w.x_m, w.y_m) for w in plan.waypoints]
    for ob in world.obstacles:
        # The start and every waypoint stay clear of the steel by more than a shell.
        for px, py in pts:
            assert nearest_point(ob, px, py)[2] > 0.03 + 0.05
    boxes = [o for o in variant.obstacles if o.kind == "box"]
    for ob in boxes:
        # Met on a leg: within half a side plus a shell radius of the path, and in the
        # sector: seen within ±sector_deg when the robot, coming along that leg, is 6 cm
        # (the detection range randomize assumes) from the box's side.
        legs = [(a, b) for a, b in itertools.pairwise(pts)
                if _seg_dist(ob.x_m, ob.y_m, *a, *b) <= ob.size_m / 2 + 0.03 + 1e-9]
        assert legs, ob
        bearings = [_bearing_on_leg(ob.x_m, ob.y_m, ob.size_m / 2 + 0.06 + 0.03, *a, *b)
                    for a, b in legs]
        assert any(b is not None and abs(b) <= sector_deg + 1e-9 for b in bearings), (
            ob, bearings)
    centres = [(o.x_m, o.y_m, o.size_m) for o in boxes]
    for i, (x1, y1, s1) in enumerate(centres):
        for x2, y2, s2 in centres[i + 1:]:
            assert math.hypot(x1 - x2, y1 - y2) > (s1 + s2) * math.sqrt(0.5) + 0.12 - 1e-9


def _bearing_on_leg(px, py, back_m, ax, ay, bx, by) -> float | None:
    """Bearing (deg) of (px, py) from the point `back_m` before its projection on the leg
    a→b, relative to the leg's heading; None if that point is before the leg's start."""
    length = math.hypot(bx - ax, by - ay)
    ux, uy = (bx - ax) / length, (by - ay) / length
    s = (px - ax) * ux + (py - ay) * uy
    if s - back_m < 0:
        return None
    rx, ry = ax + ux * (s - back_m), ay + uy * (s - back_m)
    rel_x = ux * (px - rx) + uy * (py - ry)
    rel_y = -uy * (px - rx) + ux * (py - ry)
    return math.degrees(math.atan2(rel_y, rel_x))


def _seg_dist(px, py, ax, ay, bx, by) -> float:
    ux, uy = bx - ax, by - ay
    t = max(0.0, min(1.0, ((px - ax) * ux + (py - ay) * uy) / (ux * ux + uy * uy)))
    return math.hypot(px - ax - t * ux, py - ay - t * uy)


@pytest.mark.parametrize("name", ["paper_right", "several_obstacles", "wall", "no_obstacle"])
def test_randomize_gives_valid_reachable_variants(name):
    """Seeded variants validate, keep start and goals clear, put boxes on the path within
    the placement sector, and leave room for a robot between any two boxes."""
    base = load_scenario(next(p for p in SHIPPED if p.stem == name))
    seeds = set()
    for seed in range(25):
        variant = randomize(base, np.random.default_rng(seed))
        check_variant(base, variant)
        seeds.add(variant.sim.seed)
    assert len(seeds) == 25


def test_randomize_is_deterministic_per_rng_seed():
    """The same rng seed gives the same variant; another seed another one."""
    base = load_scenario(next(p for p in SHIPPED if p.stem == "paper_right"))
    a = randomize(base, np.random.default_rng(5))
    b = randomize(base, np.random.default_rng(5))
    c = randomize(base, np.random.default_rng(6))
    assert a == b and a != c


def test_randomize_keeps_boxes_in_a_narrow_sector():
    """With a sector narrower than the geometry allows anyway (±20°; a box within half a
    side plus a shell of the path is seen at ≤ ~28°), every box is still placed in it."""
    base = load_scenario(next(p for p in SHIPPED if p.stem == "paper_right"))
    for seed in range(10):
        variant = randomize(base, np.random.default_rng(seed), sector_deg=20.0)
        check_variant(base, variant, sector_deg=20.0)



def test_a_multi_robot_scenario_runs_each_runtime_under_its_robot_id():
    """Each robot's runtime has its own robot id (not the config's `r1` for all), so the
    progress lines of `virgort scenario` (and its status and logs) say which robot."""
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, "-m", "virgort", "scenario",
                          "config/scenarios/multi_robot.toml"], cwd=root,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode in (0, 1), out.stderr
    lines = [ln for ln in out.stderr.splitlines() if ln.strip().startswith("t =")]
    assert lines, out.stderr
    for ln in lines:
        ids = [w.split(":")[0] for w in ln.split()[4:]]
        assert ids == ["r1", "r2", "r3"], ln
