"""Avoidance that holds on every seed (issue 10): one fixed-seed scenario per defect, run
by the real runtime against the simulated world on the virtual clock, and a fast slice
of the robustness bench (`python -m bench.robustness`, docs/robustness.md).

Each geometry failed on the code before the fix (the docstrings say how); the fix it
guards is named there too.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from virgort.config import DetectorConfig
from virgort.detector import Detector
from virgort.harness import run_scenario, scenario_config
from virgort.messages import MagSample
from virgort.sim.scenario import Scenario

pytestmark = pytest.mark.slow

UT = 1e-6


def _run(start, points, obstacles, *, speed, noise, seed, duration=90.0):
    x, y, heading = start
    scen = Scenario.model_validate({
        "name": "robustness",
        "robot": {"x_m": x, "y_m": y, "heading_deg": heading, "cruise_speed_mps": speed},
        "waypoints": [{"x_m": px, "y_m": py} for px, py in points],
        "obstacles": obstacles,
        "sim": {"seed": seed, "duration_s": duration, "mag_noise_ut": noise},
    })
    res = run_scenario(scen, scenario_config(scen))
    return res.robots[0]


def _box(x, y, size, yaw_deg):
    return {"kind": "box", "x_m": x, "y_m": y, "size_m": size, "yaw_deg": yaw_deg}


# ---------------------------------------------------------------------------
# Defect 1: steel behind or abeam read as a robot ahead (the robot_sector flip)


def test_box_past_a_corner_is_not_mirrored_into_a_phantom_ahead():
    """A box just past a corner, met from the side while the robot swings onto the new
    leg. Before the fix its field, falling back past abeam, was mirrored into "a robot
    ahead on the other side" and the robot turned toward the steel (1 contact); now a
    rear reading is mirrored only while it grows as the robot drives forward, and never
    toward a side where steel was just seen."""
    r = _run((0.0, 0.0, 0.0), [(0.4, 0.0), (0.728, 0.377)],
             [_box(0.49, 0.136, 0.079, 80.7)], speed=0.03, noise=10.0, seed=1265333339)
    assert r.contacts == 0, r.avoidance_events
    assert r.reached_target


def test_two_boxes_with_a_gap_no_turn_toward_steel():
    """Two boxes either side of the path, 10 cm apart. Before the fix the robot, passing
    between them, read a box falling behind as a robot ahead, turned toward it and hit
    a box (1 contact on 00ec10b; 7 with only this fix reverted); now it passes."""
    r = _run((0.0, 0.0, 0.0), [(0.9, 0.0)],
             [_box(0.40, 0.081, 0.065, 72.4), _box(0.459, -0.0805, 0.065, 71.1)],
             speed=0.03, noise=3.0, seed=598289795)
    assert r.contacts == 0, r.avoidance_events
    assert r.reached_target


# ---------------------------------------------------------------------------
# Defect 2: a reference frozen for minutes (hold counter reset by every flag)


def test_phantom_that_keeps_flagging_does_not_freeze_the_reference():
    """A body-fixed step of 22 µT (just under the 25 µT threshold: what a reference that
    absorbed part of a box leaves behind) at 10 µT noise crosses the threshold again and
    again. Before the fix each flag reset the hold-out count, so the reference stayed
    frozen and the flags went on for the whole 2 minutes (dozens of stop-turn-go
    cycles); now the time since the last admission is bounded whatever the flags do:
    the reference re-warms and the flags stop."""
    rng = np.random.default_rng(21)
    det = Detector(DetectorConfig())
    n = 120 * 80
    raised, was = [], False
    for i in range(n):
        step = 22e-6 if i >= 400 else 0.0
        noise = rng.normal(0.0, 10e-6, 3)
        out = det.update(MagSample(i / 80, i, 30e-6 + step + noise[0], noise[1],
                                   -40e-6 + noise[2], 0.0), v=0.03)
        if out.flagged and not was:
            raised.append(i / 80)
        was = out.flagged
    assert raised, "the step never crossed the threshold: the test shows nothing"
    # Bounded: no flag later than hold_max (10 s) after the step, plus 2 s of slack
    # (before the fix they went on to the end, at 119.7 s).
    assert max(raised) < 400 / 80 + 800 / 80 + 2.0, raised
    assert det.stats.rewarms >= 1


# ---------------------------------------------------------------------------
# Defect 3: a flag that stays up hides the obstacle (rising edge only)


def test_sustained_flag_that_closes_in_rearms_the_protocol():
    """A four-leg route at 5 cm/s among four boxes (seed fixed). After a detour the flag
    of a box stayed up, the robot resumed under it and drove into the box: the protocol
    starts only on a rising edge. Now a sustained flag whose |ΔB| keeps growing while
    the robot drives (TRACKING, DETOUR) starts the protocol again."""
    r = _run((0.0, 0.0, 92.0),
             [(0.1667, 0.622), (-0.3704, 0.2165), (-0.592, 0.6074), (-0.3473, 0.9324)],
             [_box(0.0119, 0.4659, 0.08, 3.1), _box(0.0583, 0.2235, 0.08, 54.6),
              _box(-0.1729, 0.3165, 0.08, 57.6), _box(-0.4373, 0.4363, 0.08, 55.3)],
             speed=0.05, noise=3.0, seed=877744062, duration=180.0)
    assert r.contacts == 0, r.avoidance_events
    assert r.reached_target


# ---------------------------------------------------------------------------
# Found by the bench: a braked stop that doubled its deceleration


def test_braked_stop_in_detour_does_not_tumble():
    """At 5 cm/s (above the stability speed) a second box is detected during the detour
    at the same instant as a drivetrain tick. The stop went out at once as a second
    drivetrain step in that instant: twice the braking deceleration within one physics
    step (0.6 m/s² against the 0.5 m/s² tumble limit), and the ball tumbled at 8.9 s.
    Now the ramp waits for the next tick when the drivetrain has already stepped."""
    r = _run((0.0, 0.0, 0.0), [(0.9, 0.0)],
             [_box(0.3529, 0.1107, 0.0707, 62.7), _box(0.3583, -0.0328, 0.0707, 23.0)],
             speed=0.05, noise=3.0, seed=485297596)
    assert not r.tumbled
    assert r.reached_target


# ---------------------------------------------------------------------------
# A fast slice of the bench


@pytest.mark.parametrize(("family", "noise", "speed"), [
    ("box_near_path", 3.0, 0.03), ("grazing_box", 10.0, 0.05), ("two_boxes_gap", 3.0, 0.03),
    ("box_past_corner", 10.0, 0.05), ("wall_crossing", 3.0, 0.05),
    ("wall_alongside", 10.0, 0.03), ("multi_leg", 3.0, 0.05),
])
def test_bench_slice(family, noise, speed):
    """Case 0 of one cell of each family (the cells alternate noise and speed) runs,
    reports figures, and reaches its goal without contact."""
    from bench.robustness import run_case, summarise

    row = run_case((family, noise, speed, 0))
    assert row["outcome"] in ("reached", "timeout", "tumble")
    assert row["min_clearance_cm"] is None or math.isfinite(row["min_clearance_cm"])
    assert row["sim_time_s"] > 1.0
    (cell,) = summarise([row])
    assert cell["runs"] == 1 and cell["reached_pct"] in (0.0, 100.0)
    assert row["reached"] and row["contacts"] == 0, row
