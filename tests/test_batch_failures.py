"""`virgort batch --failures DIR` writes each failed variant as a scenario file that
`virgort scenario` runs again to the same failure (A10)."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib

import numpy as np
import pytest

from tests.helpers import ROOT
from virgort.config import VirgoConfig, load_config
from virgort.harness import scenario_config
from virgort.sim.scenario import (
    load_scenario,
    parse_scenario,
    randomize,
    reproducible_toml,
    scenario_to_toml,
)

SCEN = ROOT / "config" / "scenarios"


def virgort(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "virgort", *args], capture_output=True,
                          text=True, cwd=ROOT, timeout=600)


@pytest.mark.parametrize("name", sorted(p.stem for p in SCEN.glob("*.toml")))
def test_scenario_to_toml_round_trips(name: str) -> None:
    """Every shipped scenario (single and multi-robot, walls, parked robots, [set])
    written back reads as an equal Scenario."""
    scen = load_scenario(SCEN / f"{name}.toml")
    back = parse_scenario(tomllib.loads(scenario_to_toml(scen)))
    assert back.model_dump() == scen.model_dump()


def test_reproducible_toml_keeps_config_file_set_and_cli(tmp_path) -> None:
    """The written file gives exactly the effective config from the defaults alone:
    a --config file's value, the scenario's [set], --set and the variant's seed."""
    cfg_file = tmp_path / "c.toml"
    cfg_file.write_text("[detector]\nthreshold_ut = 27.0\n")
    scen = load_scenario(SCEN / "paper_right.toml")
    variant = randomize(scen, np.random.default_rng(5))
    cfg = scenario_config(variant, base=load_config(cfg_file),
                          overrides=["controller.cruise_speed_mps=0.025"])
    text = reproducible_toml(variant, cfg, comments=["a comment"])
    assert text.startswith("# a comment\n")
    again = parse_scenario(tomllib.loads(text))
    assert again.config(VirgoConfig()) == cfg
    assert again.obstacles == variant.obstacles and again.waypoints == variant.waypoints
    assert again.sim.seed == variant.sim.seed
    # The --set wins over [robot]'s cruise speed, in the file as in the run.
    assert cfg.controller.cruise_speed_mps == 0.025 and cfg.detector.threshold_ut == 27.0


@pytest.mark.slow
def test_failed_variant_file_reproduces_the_failure(tmp_path) -> None:
    """fast_approach with braking off (stability speed at the motors' limit) tumbles in
    batch; each written runN.toml, run with `virgort scenario`, tumbles the same way,
    with the same contacts and turn."""
    out = tmp_path / "fails"
    res = virgort("batch", str(SCEN / "fast_approach.toml"), "--runs", "2", "--seed", "3",
                  "--jobs", "1", "--json", "--set", "avoidance.stability_speed_mps=0.062",
                  "--failures", str(out))
    assert res.returncode == 1, res.stderr
    rep = json.loads(res.stdout)
    assert rep["tumble_rate"] == 1.0 and len(rep["failures"]) == 2
    assert sorted(p.name for p in out.iterdir()) == ["run0.toml", "run1.toml"]
    for row in rep["failures"]:
        path = out / f"run{row['run']}.toml"
        text = path.read_text()
        assert '"avoidance.stability_speed_mps" = 0.062' in text
        scen = load_scenario(path)
        assert [(o.x_m, o.y_m, o.yaw_deg) for o in scen.obstacles] == [
            (o["x_m"], o["y_m"], o["yaw_deg"]) for o in row["obstacles"]]
        again = virgort("scenario", str(path), "--json", "--quiet")
        assert again.returncode == 1, again.stderr
        s = json.loads(again.stdout)
        assert (s["tumbled"], s["contacts"], [e["turn"] for e in s["avoidance_events"]]) == (
            row["tumbled"], row["contacts"], row["turns"])
        assert s["sim_time_s"] == row["sim_time_s"]


def test_failures_dir_that_is_a_file_is_one_line(tmp_path) -> None:
    f = tmp_path / "afile"
    f.write_text("x")
    res = virgort("batch", str(SCEN / "paper_right.toml"), "--runs", "1", "--failures", str(f))
    assert res.returncode == 2 and "--failures" in res.stderr and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_reproducible_toml_keeps_a_cruise_speed_set_back_to_the_default() -> None:
    """fast_approach's [robot] cruises at 6 cm/s; `--set controller.cruise_speed_mps=0.03`
    (the built-in default) must still win in the written file."""
    scen = load_scenario(SCEN / "fast_approach.toml")
    cfg = scenario_config(scen, overrides=["controller.cruise_speed_mps=0.03"])
    assert cfg.controller.cruise_speed_mps == VirgoConfig().controller.cruise_speed_mps
    again = parse_scenario(tomllib.loads(reproducible_toml(scen, cfg)))
    assert again.config(VirgoConfig()).controller.cruise_speed_mps == 0.03
