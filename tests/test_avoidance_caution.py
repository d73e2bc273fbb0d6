"""Caution before the flag (issue 10, third round; docs/control.md, "Caution before the
flag").

Above the stability speed the stop is braked: 8 mm and more at 5 cm/s. A box met
corner-first flags only a few millimetres outside the shell (a corner's field is weaker
than a face's), and so does the first box of a gap (the two fields cancel). The flag's
own field is already there before it rises: while the slow mean of |ΔB| is at or above
`avoidance.caution_ut`, TRACKING runs at the careful speed, so the flag that follows
stops the ball abruptly. Pure tables first, then fixed-seed scenarios of the robustness
bench on the virtual clock that failed before (the docstrings say how).
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from virgort.control import avoidance as av
from virgort.control import rules
from virgort.control.pure_pursuit import PursuitParams
from virgort.units import UT

P = av.AvoidParams(pursuit=PursuitParams(cruise_speed=0.05), stability_speed=0.04)
OFF = replace(P, caution=0.0)
TRACKING = av.AvoidState(mode=av.Mode.TRACKING, since=0.0)


def _feed(watch: rules.FlagWatch, magnitudes_ut, params=P) -> rules.FlagWatch:
    for m in magnitudes_ut:
        watch, _ = rules.watch_flag(watch, False, m * UT, 0.0, 0.05, av.Mode.TRACKING,
                                    params, math.pi / 2)
    return watch


def test_the_caution_mean_follows_the_magnitude_on_every_sample():
    w = _feed(rules.FlagWatch(), [16.0] * 8)
    # One-pole over 8 samples: after 8 samples of a step, 1 - (7/8)^8 of it.
    assert w.near == pytest.approx(16.0 * UT * (1 - (7 / 8) ** 8))
    assert _feed(rules.FlagWatch(), [16.0] * 8, OFF).near == 0.0


@pytest.mark.parametrize(("magnitude_ut", "samples", "cautious"), [
    (8.0, 200, False),  # noise-level fields never slow the robot
    (11.5, 200, False),  # just under the level
    (13.0, 200, True),
    (30.0, 5, True),  # a fast rise crosses the level in a few samples
    (30.0, 2, False),  # a short spike does not
])
def test_caution_slows_tracking_only_at_or_above_the_level(magnitude_ut, samples, cautious):
    w = _feed(rules.FlagWatch(), [magnitude_ut] * samples)
    out = rules.caution(TRACKING, w, 10.0, P)
    if cautious:
        assert out is not None and out.careful_until == pytest.approx(10.0 + rules.CAUTION_HOLD_S)
    else:
        assert out is None


def test_caution_off_and_refresh_at_most_twice_a_hold():
    w = _feed(rules.FlagWatch(), [30.0] * 40)
    assert rules.caution(TRACKING, w, 10.0, OFF) is None
    first = rules.caution(TRACKING, w, 10.0, P)
    assert first is not None
    # Refreshed only once less than half a hold is left: no state to send every sample.
    assert rules.caution(first, w, 10.0 + 0.4 * rules.CAUTION_HOLD_S, P) is None
    again = rules.caution(first, w, 10.0 + 0.6 * rules.CAUTION_HOLD_S, P)
    assert again is not None
    assert again.careful_until == pytest.approx(10.0 + 1.6 * rules.CAUTION_HOLD_S)


def test_a_cautious_state_tracks_at_the_careful_speed():
    from virgort.messages import Pose

    pose = Pose(t=0.0, seq=0, x=0.2, y=0.0, yaw=0.0, v=0.05, omega=0.0)
    w = _feed(rules.FlagWatch(), [30.0] * 40)
    st = rules.caution(TRACKING, w, 1.0, P)
    assert st is not None
    _, out, _ = av.step(st, 1.01, pose, (0.8, 0.0), P)
    assert 0.5 * (out.left + out.right) * P.pursuit.shell_ratio == pytest.approx(0.036)
    _, out, _ = av.step(TRACKING, 1.01, pose, (0.8, 0.0), P)
    assert 0.5 * (out.left + out.right) * P.pursuit.shell_ratio == pytest.approx(0.05)


# ---------------------------------------------------------------------------
# Scenarios (real runtime, simulated world, virtual clock)


def _run(points, obstacles, *, speed, noise, seed, duration):
    from virgort.cli.harness import run_scenario, scenario_config
    from virgort.sim.scenario import Scenario

    scen = Scenario.model_validate({
        "name": "caution",
        "robot": {"x_m": 0.0, "y_m": 0.0, "heading_deg": 0.0, "cruise_speed_mps": speed},
        "waypoints": [{"x_m": px, "y_m": py} for px, py in points],
        "obstacles": obstacles,
        "sim": {"seed": seed, "duration_s": duration, "mag_noise_ut": noise},
    })
    return run_scenario(scen, scenario_config(scen)).robots[0]


def _box(x, y, size, yaw_deg):
    return {"kind": "box", "x_m": x, "y_m": y, "size_m": size, "yaw_deg": yaw_deg}


@pytest.mark.slow
def test_a_box_met_corner_first_at_cruise_is_stopped_short_of():
    """`bench.robustness` box_near_path, 10 µT, 5 cm/s, case 22: a 5.4 cm box turned 26°
    shows the robot a corner. The flag rose 4.7 mm before contact, at 5 cm/s, and the
    braked stop ran into it (1 contact). With the caution the robot is at 3.6 cm/s when
    the flag rises and stops abruptly."""
    r = _run([(0.8, 0.0)], [_box(0.41424524079768693, -0.02099733091109768,
                                 0.05398661072196867, 26.04509149473355)],
             speed=0.05, noise=10.0, seed=934242079, duration=60.6)
    assert r.contacts == 0, r.avoidance_events
    assert r.reached_target
    first = r.avoidance_events[0]
    assert first["braked"] is False and first["speed_at_detection_mps"] < 0.04


@pytest.mark.slow
def test_the_first_box_of_a_gap_met_at_cruise_is_stopped_short_of():
    """two_boxes_gap, 3 µT, 5 cm/s, case 26: the braked stop at the first flag left the
    robot in the gap, the 90° turn faced the other box, and the detour ran into it before
    the sustained flag re-armed (1 contact). With the caution the first stop is abrupt,
    8 mm further out, and the detour passes."""
    r = _run([(0.9, 0.0)], [_box(0.3611123863828911, 0.0783036841630779, 0.05327119114338774,
                                 18.008395866628526),
                            _box(0.36323325042296306, -0.050414811855078207,
                                 0.05327119114338774, 62.640895896521045)],
             speed=0.05, noise=3.0, seed=782878059, duration=88.8)
    assert r.contacts == 0, r.avoidance_events
    assert r.reached_target

