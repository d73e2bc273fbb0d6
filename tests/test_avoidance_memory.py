"""The steel memory and the careful speed (issue 10, narrow gaps and fast detours).

A detection says where steel is; the protocol remembers it for `memory_s` and chooses
a detour that clears what it met before (`choose_detour`), and near steel it has just
met it drives below the stability speed (`careful_pursuit`), so the next stop is abrupt.
Pure tables first, then two fixed-seed scenarios on the virtual clock that failed
before (the docstrings say how).
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from virgort.control import avoidance as av
from virgort.control import detour as dt
from virgort.control.pure_pursuit import PursuitParams
from virgort.messages import Pose

P = av.AvoidParams(pursuit=PursuitParams(cruise_speed=0.05), stability_speed=0.04)


def _pose(x=0.0, y=0.0, yaw=0.0, v=0.0):
    return Pose(t=0.0, seq=0, x=x, y=y, yaw=yaw, v=v, omega=0.0)


def _detect(state, t, pose, alpha, params=P):
    new, out, ev = av.on_detection(state, t, pose, alpha, params)
    assert out is not None and ev is not None
    return new


def _tracking():
    return av.AvoidState(mode=av.Mode.TRACKING, since=0.0)


# ---------------------------------------------------------------------------
# Memory


def test_steel_at_puts_the_obstacle_beyond_the_detection_range_along_the_bearing():
    x, y = dt.steel_at(_pose(0.1, 0.2, math.pi / 2), -math.pi / 2)  # right of +y is +x
    assert x == pytest.approx(0.1 + dt.DETECT_REACH + dt.OBSTACLE_R)
    assert y == pytest.approx(0.2, abs=1e-12)


def test_a_first_detection_keeps_eq5_exactly():
    """Nothing met before: the paper's P_I and its 90° turn, bit for bit."""
    pose = _pose(0.3, 0.0, 0.0)
    st = _detect(_tracking(), 1.0, pose, math.radians(-15.0))
    p_i, yaw = dt.choose_detour(pose, st, (0.8, 0.0), P)
    assert p_i == av.intermediate_waypoint(0.3, 0.0, st.target_yaw, st.alpha, P.detour_dist)
    assert yaw == st.target_yaw


@pytest.mark.parametrize(
    ("earlier_alpha_deg", "alpha_deg", "expect_eq5"),
    [
        # steel met on the left, now steel on the right: eq. (5) turns CCW into the
        # left one → searched
        (45.0, -45.0, False),
        # the mirror image
        (-45.0, 45.0, False),
        # the same box twice, on the same side: eq. (5) turns away from both → kept
        (-50.0, -40.0, True),
    ],
)
def test_a_detour_toward_steel_met_before_is_replaced(earlier_alpha_deg, alpha_deg, expect_eq5):
    pose = _pose(0.4, 0.0, 0.0)
    st = _detect(_tracking(), 1.0, pose, math.radians(earlier_alpha_deg))
    st = replace(st, mode=av.Mode.DETOUR)
    st = _detect(st, 3.0, pose, math.radians(alpha_deg))
    eq5 = av.intermediate_waypoint(pose.x, pose.y, st.target_yaw, st.alpha, P.detour_dist)
    p_i, yaw = dt.choose_detour(pose, st, (0.9, 0.0), P)
    assert (p_i == eq5) is expect_eq5
    # Whatever it chose, the leg to P_I does not come nearer either obstacle than
    # CLEARANCE (or than the robot already is).
    for _, cx, cy in st.steel:
        need = min(dt.CLEARANCE, math.hypot(cx - pose.x, cy - pose.y))
        assert dt.seg_dist(pose.x, pose.y, *p_i, cx, cy) >= need - 1e-9
    assert yaw == pytest.approx(math.atan2(p_i[1] - pose.y, p_i[0] - pose.x)) or expect_eq5


def test_boxed_in_the_robot_backs_out_rather_than_squeezing_through():
    """Steel on both sides ahead and the goal straight on through the gap: no forward
    P_I clears, so the detour goes back (x below the robot's)."""
    pose = _pose(0.4, 0.0, 0.0)
    st = _detect(_tracking(), 1.0, pose, math.radians(50.0))
    st = replace(st, mode=av.Mode.DETOUR)
    st = _detect(st, 2.0, pose, math.radians(-50.0))
    p_i, _ = dt.choose_detour(pose, st, (0.9, 0.0), P)
    assert p_i[0] < pose.x


def test_memory_forgets_after_memory_s_and_keeps_at_most_max_steel():
    st = _tracking()
    pose = _pose()
    for i in range(dt.MAX_STEEL + 3):
        st = replace(_detect(st, float(i), pose, 0.3), mode=av.Mode.TRACKING)
    assert len(st.steel) == dt.MAX_STEEL
    assert st.steel[-1][0] == float(dt.MAX_STEEL + 2)
    late = _detect(st, 100.0, pose, 0.3)  # 30 s memory: all the others are too old
    assert [s[0] for s in late.steel] == [100.0]
    none = _detect(_tracking(), 0.0, pose, 0.3, replace(P, memory_s=0.0))
    none = _detect(replace(none, mode=av.Mode.TRACKING), 1.0, pose, 0.3, replace(P, memory_s=0.0))
    assert [s[0] for s in none.steel] == [1.0]


def test_the_memory_survives_the_end_of_the_episode():
    pose = _pose(0.2, 0.0, 0.0)
    st = _detect(_tracking(), 1.0, pose, 0.4)
    st = replace(st, mode=av.Mode.DETOUR, since=1.0, intermediate=(0.2, 0.0001))
    new, _, events = av.step(st, 2.0, pose, (0.8, 0.0), P)
    assert events[-1].reason == "intermediate reached"
    assert new.mode is av.Mode.TRACKING and new.alpha is None
    assert new.steel == st.steel


# ---------------------------------------------------------------------------
# Careful speed


def test_careful_pursuit_caps_cruise_below_the_stability_speed():
    law = dt.careful_pursuit(P)
    assert law.cruise_speed == pytest.approx(0.9 * 0.04)
    slow = replace(P, pursuit=PursuitParams(cruise_speed=0.03))
    assert dt.careful_pursuit(slow) is slow.pursuit


def test_tracking_stays_careful_for_careful_s_after_a_detour():
    pose = _pose(0.2, 0.0, 0.0, v=0.036)
    st = replace(_detect(_tracking(), 1.0, pose, 0.4), mode=av.Mode.DETOUR, since=1.0,
                 intermediate=(0.2, 0.0001))
    tracking, _, _ = av.step(st, 2.0, pose, (0.8, 0.0), P)
    assert tracking.careful_until == pytest.approx(2.0 + P.careful_s)

    def forward(t):
        _, out, _ = av.step(tracking, t, pose, (0.8, 0.0), P)
        return 0.5 * (out.left + out.right) * P.pursuit.shell_ratio

    assert forward(2.1) == pytest.approx(0.036, abs=1e-9)
    assert forward(2.0 + P.careful_s + 0.1) == pytest.approx(0.05, abs=1e-9)


def test_the_detour_itself_runs_below_the_stability_speed():
    pose = _pose(0.0, 0.0, 0.0)
    st = replace(_detect(_tracking(), 1.0, pose, 0.4), mode=av.Mode.DETOUR, since=1.0,
                 intermediate=(0.5, 0.0))
    _, out, _ = av.step(st, 1.1, pose, (0.8, 0.0), P)
    assert 0.5 * (out.left + out.right) * P.pursuit.shell_ratio <= 0.9 * 0.04 + 1e-12


# ---------------------------------------------------------------------------
# Scenarios (real runtime, simulated world, virtual clock)


def _run(points, obstacles, *, speed, noise, seed, duration=90.0):
    from virgort.cli.harness import run_scenario, scenario_config
    from virgort.sim.scenario import Scenario

    scen = Scenario.model_validate({
        "name": "memory",
        "robot": {"x_m": 0.0, "y_m": 0.0, "heading_deg": 0.0, "cruise_speed_mps": speed},
        "waypoints": [{"x_m": px, "y_m": py} for px, py in points],
        "obstacles": obstacles,
        "sim": {"seed": seed, "duration_s": duration, "mag_noise_ut": noise},
    })
    return run_scenario(scen, scenario_config(scen)).robots[0]


def _box(x, y, size, yaw_deg):
    return {"kind": "box", "x_m": x, "y_m": y, "size_m": size, "yaw_deg": yaw_deg}


@pytest.mark.slow
def test_a_gap_narrower_than_it_looks_is_not_squeezed_through():
    """`bench.robustness` two_boxes_gap, 3 µT, 3 cm/s, case 8: a 7 cm gap for a 6 cm
    shell. Before the memory the robot bounced left, right, left, right and pushed
    through (2 contacts); now the third detour backs out and goes round."""
    r = _run([(0.9, 0.0)], [_box(0.4823064645212972, 0.09515094130769233, 0.05319090119951629,
                                 62.513326740266095),
                            _box(0.47749980482385224, -0.047160938882090365,
                                 0.05319090119951629, 32.963318404228296)],
             speed=0.03, noise=3.0, seed=1589126229, duration=108.0)
    assert r.contacts == 0, r.avoidance_events
    assert r.reached_target


@pytest.mark.slow
def test_a_second_box_met_during_a_fast_detour_is_stopped_short_of():
    """two_boxes_gap, 3 µT, 5 cm/s, case 4: the eq. (5) detour from the first box heads
    at the second; at cruise (5 cm/s, braked: 8 mm and more) the robot ran into it
    (1 contact); at the careful speed the stop is abrupt."""
    r = _run([(0.9, 0.0)], [_box(0.352856683482198, 0.11069248245513993, 0.07066942614587235,
                                 62.747025768507235),
                            _box(0.3583451120010497, -0.032796115292945315,
                                 0.07066942614587235, 23.001060317340627)],
             speed=0.05, noise=3.0, seed=485297596, duration=88.8)
    assert r.contacts == 0, r.avoidance_events
    assert r.reached_target
