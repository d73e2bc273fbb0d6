"""Scenario validation: layouts that can only fail are refused with the field named,
`config check` validates scenario files, tracebacks became one-line errors, and
`--set sim.duration_s` shortens a run. CLI behaviour through subprocesses."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import ROOT
from virgort.config import VirgoConfig, load_config
from virgort.errors import ConfigError, ScenarioError
from virgort.sim.scenario import load_scenario, randomize

SCEN = ROOT / "config" / "scenarios"
WP = "[[waypoints]]\nx_m = 0.5\ny_m = 0.0\n"


def virgort(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "virgort", *args], capture_output=True,
                          text=True, cwd=ROOT, timeout=timeout)


def one_line_error(res: subprocess.CompletedProcess[str], *words: str) -> None:
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    assert "Traceback" not in res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])


def box(x: float, y: float, size: float = 0.08) -> str:
    return f'[[obstacles]]\nkind = "box"\nx_m = {x}\ny_m = {y}\nsize_m = {size}\n'


# (file text, the field the error must name, a word of the reason)
LAYOUTS = [
    (WP + box(0.0, 0.0), "robot", "the start"),
    (WP + box(0.065, 0.0), "robot", "2.5 cm from"),  # surface 2.5 cm away < 3 cm shell
    (WP + box(0.5, 0.0, 0.2), "waypoints.0", "without contact"),
    ("[[waypoints]]\nx_m = 0.3\ny_m = 0\n[[waypoints]]\nx_m = 0.9\ny_m = 0\n" + box(0.3, 0.0),
     "waypoints.0", "inside"),
    (WP + '[[obstacles]]\nkind = "wall"\nx_m = 0.0\ny_m = 0.01\nyaw_deg = 0.0\n', "robot",
     "infinite wall"),
    (WP + '[[obstacles]]\nkind = "robot"\nx_m = 0.04\ny_m = 0.0\n', "robot", "a robot"),
    ('[[robots]]\nid = "a"\nwaypoints = [{x_m = 1.0, y_m = 0.0}]\n'
     '[[robots]]\nid = "b"\nwaypoints = [{x_m = 0.0, y_m = 1.0}]\n', "robots.1",
     "two shell radii"),
    ('[[robots]]\nid = "a"\nwaypoints = [{x_m = 1.0, y_m = 0.0}]\n'
     '[[robots]]\nid = "b"\nx_m = 0.5\nwaypoints = [{x_m = 0.5, y_m = 0.5}]\n' + box(0.5, 0.5),
     "robots.1.waypoints.0", "without contact"),
    ('[[robots]]\nid = "parked0"\nwaypoints = [{x_m = 1.0, y_m = 0.0}]\n'
     '[[obstacles]]\nkind = "robot"\nx_m = 0.5\ny_m = 0.5\n', "robots.0.id", "parked0"),
    ('[[robots]]\nid = "a"\nwaypoints = [{x_m = 1.0, y_m = 0.0}]\n'
     '[[robots]]\nid = "b"\ny_m = 0.3\ncruise_speed_mps = 1e9\n'
     'waypoints = [{x_m = 1.0, y_m = 0.3}]\n', "robots.1.cruise_speed_mps", "above the motors"),
]


@pytest.mark.parametrize(("text", "field", "words"), LAYOUTS)
def test_layout_that_can_only_fail_is_refused(tmp_path, text: str, field: str,
                                               words: str) -> None:
    """A15/B1: the error is a ScenarioError naming the file and the field."""
    p = tmp_path / "s.toml"
    p.write_text(text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(p)
    assert err.value.field == field and str(p) in str(err.value) and words in str(err.value)


def test_layout_just_clear_is_accepted(tmp_path) -> None:
    """A box whose surface is just over a shell radius from the start loads."""
    p = tmp_path / "s.toml"
    p.write_text(WP + box(0.0705, 0.0))
    load_scenario(p)


def test_layout_uses_the_configured_shell_radius(tmp_path) -> None:
    """The check follows robot.shell_radius_m, here set in [set]."""
    p = tmp_path / "s.toml"
    p.write_text(WP + box(0.1, 0.0) + '[set]\n"robot.shell_radius_m" = 0.07\n')
    with pytest.raises(ScenarioError, match=r"7\.0 cm"):
        load_scenario(p)


def test_parked_id_clash_on_the_command_line_names_the_file(tmp_path) -> None:
    """B1: `robot 'parked0' is already in the world` became an error naming file and key."""
    p = tmp_path / "s.toml"
    p.write_text(WP + '[[obstacles]]\nkind = "robot"\nx_m = 0.3\ny_m = 0.3\n')
    one_line_error(virgort("scenario", str(p), "--set", "robot_id=parked0"),
                   str(p), "robot_id", "parked0")


@pytest.mark.parametrize("order", [0, 1])
def test_set_value_and_section_clash_is_one_line(tmp_path, order: int) -> None:
    """A7: `detector = 5` with `"detector.threshold_ut" = 30.0`, either order."""
    a, b = 'detector = 5\n', '"detector.threshold_ut" = 30.0\n'
    p = tmp_path / "s.toml"
    p.write_text(WP + "[set]\n" + (a + b if order == 0 else b + a))
    one_line_error(virgort("scenario", str(p)), str(p), "set.detector",
                   "as a value and as a section")


def test_scenario_seed_minus_one_is_one_line(tmp_path) -> None:
    p = tmp_path / "s.toml"
    p.write_text(WP + "[sim]\nseed = -1\n")
    one_line_error(virgort("scenario", str(p)), str(p), "sim.seed")


@pytest.mark.parametrize(("flag", "value"), [("--seed", "-1"), ("--jobs", "-1"),
                                              ("--runs", "0")])
def test_batch_bad_numbers_are_one_line(flag: str, value: str) -> None:
    one_line_error(virgort("batch", str(SCEN / "paper_right.toml"), "--runs", "2", flag,
                           value), flag)


def test_cross_field_error_in_a_scenario_names_file_and_key(tmp_path) -> None:
    """B1: `[robot] cruise_speed_mps = 1e9` names the file and robot.cruise_speed_mps,
    and is short."""
    p = tmp_path / "s.toml"
    p.write_text("[robot]\ncruise_speed_mps = 1e9\n" + WP)
    res = virgort("scenario", str(p))
    one_line_error(res, str(p), "robot.cruise_speed_mps", "above the motors")
    assert len(res.stderr) < 300


def test_scenario_values_are_strict(tmp_path) -> None:
    p = tmp_path / "s.toml"
    p.write_text('[[waypoints]]\nx_m = "0.5"\ny_m = 0\n')
    with pytest.raises(ScenarioError) as err:
        load_scenario(p)
    assert err.value.field == "waypoints.0.x_m"


# ---------------------------------------------------------------------------- config check


@pytest.mark.parametrize("path", sorted(SCEN.glob("*.toml")), ids=lambda p: p.stem)
def test_config_check_accepts_shipped_scenarios(path: Path) -> None:
    """C8: a shipped scenario is validated as a scenario, not refused as a config."""
    res = virgort("config", "check", str(path))
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == f"{path}: ok (scenario)"


@pytest.mark.parametrize(("text", "field"), [
    (WP + box(0.0, 0.0), "robot"),
    ('name = "x"\n[robot]\nx_m = 0.0\n', None),  # a scenario without waypoints
    (WP + '[set]\n"magnets.magnet" = "nosuch"\n', "set.magnets.magnet"),
    (WP + "[sim]\nseed = -1\n", "sim.seed"),
])
def test_config_check_validates_scenarios_as_the_run_does(tmp_path, text, field) -> None:
    p = tmp_path / "s.toml"
    p.write_text(text)
    res = virgort("config", "check", str(p))
    one_line_error(res, str(p), field or "no waypoints")
    assert res.stderr.startswith("invalid: ")


def test_config_check_scenario_takes_config_and_set() -> None:
    """The scenario is checked over --config/--set, as `virgort scenario` would run it."""
    res = virgort("config", "check", str(SCEN / "paper_right.toml"), "--set",
                  "detector.max_field_ut=20")
    one_line_error(res, "detector.threshold_ut")


# ---------------------------------------------------------------------------- duration


def test_set_sim_duration_shortens_a_scenario_run() -> None:
    """C8: `--set sim.duration_s=3` ends paper_right (about 30 s) after 3 s."""
    res = virgort("scenario", str(SCEN / "paper_right.toml"), "--json", "--quiet",
                  "--set", "sim.duration_s=3")
    s = json.loads(res.stdout)
    assert res.returncode == 1 and not s["reached_target"]
    assert 2.9 <= s["sim_time_s"] <= 3.3


def test_set_sim_duration_is_validated() -> None:
    one_line_error(virgort("scenario", str(SCEN / "paper_right.toml"), "--set",
                           "sim.duration_s=-1"), "sim.duration_s")
    one_line_error(virgort("scenario", str(SCEN / "paper_right.toml"), "--set",
                           'sim.duration_s="5"'), "sim.duration_s")


# ---------------------------------------------------------------------------- batch


def test_randomize_keeps_finite_walls_and_clears_them() -> None:
    """Issue 10: a finite wall stays where the file puts it; the added box keeps room
    for a robot from it."""
    from virgort.sim.world import Wall, nearest_point

    base = load_scenario(SCEN / "wall.toml")
    (wall,) = base.obstacles
    w = Wall(wall.x_m, wall.y_m, np.radians(wall.yaw_deg), wall.length_m)
    for seed in range(10):
        v = randomize(base, np.random.default_rng(seed))
        assert v.obstacles[0] == wall
        for ob in v.obstacles[1:]:
            assert nearest_point(w, ob.x_m, ob.y_m)[2] >= ob.size_m * 0.7071 + 0.12 - 1e-9


def test_batch_runs_a_scenario_with_a_finite_wall() -> None:
    """It used to exit 2 ("could not place a wall")."""
    res = virgort("batch", str(SCEN / "wall.toml"), "--runs", "1", "--jobs", "1", "--json",
                  "--set", "sim.duration_s=2")
    assert res.returncode in (0, 1), res.stderr
    assert json.loads(res.stdout)["runs"] == 1


@pytest.mark.slow
def test_batch_set_wins_over_the_scenarios_robot_and_set(tmp_path) -> None:
    """Issue 10 defect 4: --set wins over [robot] and [set] in batch, as in scenario.
    fast_approach cruises at 6 cm/s; with braking off (stability speed at the motor
    limit, given in [set]) it tumbles; --set brings cruise to 3 cm/s (below the true
    4.5 cm/s) and braking back on: no tumble."""
    text = (SCEN / "fast_approach.toml").read_text()
    assert "[set]" not in text
    p = tmp_path / "fa.toml"
    p.write_text(text + '\n[set]\n"avoidance.stability_speed_mps" = 0.062\n')
    res = virgort("batch", str(p), "--runs", "1", "--jobs", "1", "--seed", "3", "--json")
    assert json.loads(res.stdout)["tumble_rate"] == 1.0  # the file alone tumbles
    res = virgort("batch", str(p), "--runs", "1", "--jobs", "1", "--seed", "3", "--json",
                  "--set", "avoidance.stability_speed_mps=0.04")
    assert json.loads(res.stdout)["tumble_rate"] == 0.0, res.stdout
    q = tmp_path / "fb.toml"
    q.write_text(text)
    res = virgort("batch", str(q), "--runs", "1", "--jobs", "1", "--seed", "3", "--json",
                  "--set", "avoidance.stability_speed_mps=0.062",
                  "--set", "controller.cruise_speed_mps=0.03")
    assert json.loads(res.stdout)["tumble_rate"] == 0.0, res.stdout


def test_duration_key_is_refused_outside_scenario_runs() -> None:
    """sim.duration_s is a scenario key: `config show --set sim.duration_s` is refused."""
    with pytest.raises(ConfigError):
        load_config(None, ["sim.duration_s=5"])
    assert "duration_s" not in VirgoConfig().sim.model_dump()
