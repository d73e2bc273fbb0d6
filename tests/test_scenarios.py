"""Whole scenarios through the CLI on the virtual clock: the paper's two scenarios, the
tumble model with and without the slow-down, exit codes, bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.helpers import ROOT

SCEN = ROOT / "config" / "scenarios"


def virgort(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "virgort", *args], capture_output=True, text=True,
        cwd=ROOT, timeout=300,
    )


@pytest.mark.parametrize(("name", "turn"), [("paper_right", "ccw"), ("paper_left", "cw")])
def test_paper_scenario_reaches_target_turning_away(name: str, turn: str, tmp_path) -> None:
    """Each paper scenario reaches its target with no contact and no tumble, after
    turning away from the obstacle's side (right front → ccw, left front → cw)."""
    png = tmp_path / f"{name}.png"
    res = virgort("scenario", str(SCEN / f"{name}.toml"), "--json", "--plot", str(png))
    assert res.returncode == 0, res.stderr
    s = json.loads(res.stdout)
    assert s["reached_target"] and s["contacts"] == 0 and not s["tumbled"]
    assert s["avoidance_events"], "the obstacle was never detected"
    first = s["avoidance_events"][0]
    assert first["turn"] == turn
    assert (first["alpha_deg"] < 0) == (turn == "ccw")
    assert s["min_clearance_cm"] > 0.0 and s["realtime_factor"] > 1.0
    assert png.stat().st_size > 10_000


def test_fast_approach_brakes_and_does_not_tumble() -> None:
    """Above the stability threshold the robot brakes first and the ball stays upright
    (the caution before the flag off, so the flag meets the robot at cruise)."""
    res = virgort("scenario", str(SCEN / "fast_approach.toml"), "--json", "--quiet",
                  "--set", "avoidance.caution_ut=0")
    s = json.loads(res.stdout)
    assert res.returncode == 0, s
    assert s["avoidance_events"][0]["braked"] is True
    assert s["avoidance_events"][0]["speed_at_detection_mps"] > 0.04
    assert not s["tumbled"]


def test_fast_approach_with_caution_stops_abruptly_further_out() -> None:
    """With the caution before the flag (the default) the field's rise slows the robot
    below the stability speed before the flag: the stop is abrupt, the ball upright,
    and the clearance larger (2.38 cm against 1.16 braked)."""
    res = virgort("scenario", str(SCEN / "fast_approach.toml"), "--json", "--quiet")
    s = json.loads(res.stdout)
    assert res.returncode == 0, s
    first = s["avoidance_events"][0]
    assert first["braked"] is False and first["speed_at_detection_mps"] <= 0.04
    assert not s["tumbled"] and s["min_clearance_cm"] > 2.0


def test_fast_approach_without_slow_down_tumbles() -> None:
    """With the stability threshold at the motors' top speed (above the 6 cm/s cruise)
    the stop is abrupt, the tumble model fires and the run fails with exit code 1. (The
    caution off: with it on, its own slow-down from 6 to 5.6 cm/s, abrupt since the robot
    believes it is below the stability speed, tumbles the ball before the flag.)"""
    res = virgort("scenario", str(SCEN / "fast_approach.toml"), "--json", "--quiet",
                  "--set", "avoidance.stability_speed_mps=0.062", "--set", "avoidance.caution_ut=0")
    s = json.loads(res.stdout)
    assert res.returncode == 1
    assert s["tumbled"] is True and s["avoidance_events"][0]["braked"] is False


def test_no_obstacle_scenario_raises_no_detection() -> None:
    """With nothing magnetic around, the run reaches its target with no avoidance event."""
    res = virgort("scenario", str(SCEN / "no_obstacle.toml"), "--json", "--quiet")
    s = json.loads(res.stdout)
    assert res.returncode == 0 and s["avoidance_events"] == []


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("[[waypoints]]\nx_m = 1.0\n", "waypoints.0.y_m"),
        ("[[waypoints]]\nx_m = 1.0\ny_m = 0\n[[obstacles]]\nkind = 'box'\nx_m = 0.4\n"
         "y_m = 0\nsize_m = -1\n", "obstacles.0.size_m"),
        ("[[waypoints]]\nx_m = 1.0\ny_m = 0\n[set]\n'detector.threshold_ut' = 'high'\n",
         "detector.threshold_ut"),
        ("[[waypoints]\n", "TOML"),
        ("[[waypoints]]\nx_m = nan\ny_m = 0\n", "waypoints.0.x_m"),
        ("[robot]\nheading_deg = nan\n[[waypoints]]\nx_m = 1.0\ny_m = 0\n",
         "robot.heading_deg"),
        ("[[waypoints]]\nx_m = 1.0\ny_m = 0\n[[obstacles]]\nkind = 'box'\nx_m = nan\n"
         "y_m = 0\n", "obstacles.0.x_m"),
        ("[robot]\nx_m = inf\n[[waypoints]]\nx_m = 1.0\ny_m = 0\n", "robot.x_m"),
    ],
)
def test_bad_scenario_file_exit_2_names_field(tmp_path, text: str, field: str) -> None:
    """A malformed scenario file is rejected with exit code 2 and a message naming the
    offending field."""
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    res = virgort("scenario", str(bad), "--json")
    assert res.returncode == 2
    assert field in res.stderr and str(bad) in res.stderr
    assert res.stdout == ""


def test_bad_set_override_exit_2() -> None:
    """A bad --set on a scenario run is a usage error naming the key."""
    res = virgort("scenario", str(SCEN / "paper_right.toml"), "--set",
                  "controller.cruise_speed_mps=-2")
    assert res.returncode == 2 and "cruise_speed_mps" in res.stderr


@pytest.mark.slow
def test_batch_small_run_reports_rates() -> None:
    """`virgort batch` runs random placements and reports success/contact/tumble rates."""
    res = virgort("batch", str(SCEN / "paper_right.toml"), "--runs", "6", "--seed", "3",
                  "--json")
    rep = json.loads(res.stdout)
    assert rep["runs"] == 6
    # README: with ±90° every placement is avoided (a set ±60° fails: test_claims.py).
    assert rep["success_rate"] == 1.0 and rep["contact_rate"] == 0.0, rep["failures"]
    assert rep["tumble_rate"] == 0.0 and rep["detected_rate"] == 1.0
    assert res.returncode == 0


def test_batch_on_a_path_of_no_length_is_a_clear_error(tmp_path) -> None:
    """`virgort batch` on a scenario whose only waypoint is the start cannot place
    obstacles on the path: exit 2 with a message naming the waypoints."""
    f = tmp_path / "same.toml"
    f.write_text("[[waypoints]]\nx_m = 0.0\ny_m = 0.0\n")
    res = virgort("batch", str(f), "--runs", "2", "--jobs", "1")
    assert res.returncode == 2 and "waypoints" in res.stderr and "Traceback" not in res.stderr
