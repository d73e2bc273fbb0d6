"""The stop-turn-go state machine: every transition, eq. (5) geometry, two scenarios."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from virgort.config import VirgoConfig, with_overrides
from virgort.control.avoidance import (
    CCW,
    CW,
    AvoidParams,
    AvoidState,
    Mode,
    intermediate_waypoint,
    on_detection,
    protective_decel,
    step,
    turn_direction,
)
from virgort.control.kinematics import forward, integrate_pose, slew, wrap_angle
from virgort.errors import ConfigError
from virgort.messages import Pose

P = AvoidParams()
GOAL = (1.0, 0.0)


def pose(t=0.0, x=0.0, y=0.0, yaw=0.0, v=0.0, omega=0.0):
    return Pose(t=t, seq=0, x=x, y=y, yaw=yaw, v=v, omega=omega)


def tracking(t=0.0):
    return AvoidState(mode=Mode.TRACKING, since=t)


def detected(alpha=-0.5, v=0.05, yaw=0.0, t=1.0, params=P):
    state, out, ev = on_detection(tracking(), t, pose(t, yaw=yaw, v=v), alpha, params)
    return state, out, ev


# ---------------------------------------------------------------------------
# Free functions


@pytest.mark.parametrize(
    ("alpha", "rule", "turn"),
    [(-0.3, CCW, CCW), (0.3, CCW, CW), (-1e-6, CW, CCW), (0.0, CCW, CCW), (0.0, CW, CW)],
)
def test_turn_direction_table(alpha, rule, turn):
    """Right-front (α < 0) turns CCW, left-front CW, dead ahead follows the rule."""
    assert turn_direction(alpha, rule) == turn


@pytest.mark.parametrize(
    ("x", "y", "heading_after", "alpha", "out"),
    [
        # Heading +x, obstacle 30° right-front, turned CCW to +y: P_I at bearing 60°.
        (0.0, 0.0, math.pi / 2, -math.pi / 6, (0.12 * 0.5, 0.12 * math.sqrt(3) / 2)),
        # Mirror: obstacle 30° left-front, turned CW to −y: P_I at bearing −60°.
        (0.0, 0.0, -math.pi / 2, math.pi / 6, (0.06, -0.12 * math.sqrt(3) / 2)),
        # Dead ahead, turned CCW from +x: straight to the left.
        (1.0, 2.0, math.pi / 2, 0.0, (1.0, 2.12)),
    ],
)
def test_intermediate_waypoint_table(x, y, heading_after, alpha, out):
    """Eq. (5) read as P_I = P_O + L1·R(α)·Y_O(after the turn), hand-computed."""
    assert intermediate_waypoint(x, y, heading_after, alpha, 0.12) == pytest.approx(out)


def test_protective_decel():
    """Above the stability speed only brake_decel is allowed, below it the motor's."""
    assert protective_decel(0.05, P) == P.brake_decel
    assert protective_decel(-0.05, P) == P.brake_decel
    assert protective_decel(0.03, P) == P.max_decel


def test_params_from_config():
    """from_config converts degrees and takes max_decel from the drivetrain section."""
    cfg = with_overrides(VirgoConfig(), ["avoidance.zero_alpha_turn=cw", "avoidance.turn_deg=60"])
    p = AvoidParams.from_config(cfg.avoidance, cfg.controller, cfg.robot, cfg.drivetrain)
    assert p.zero_alpha_turn == CW
    assert p.turn_angle == pytest.approx(math.pi / 3)
    assert p.max_decel == cfg.drivetrain.max_decel_mps2
    assert p.pursuit.lookahead_min == cfg.controller.lookahead_min_m
    # Ranges and brake ≤ max decel are the config's to check (one place, as in Nav2).
    with pytest.raises(ConfigError) as err:
        with_overrides(VirgoConfig(), ["avoidance.brake_decel_mps2=5.0"])
    assert err.value.field == "avoidance.brake_decel_mps2"
    with pytest.raises(ConfigError):
        AvoidParams(zero_alpha_turn=0)


# ---------------------------------------------------------------------------
# on_detection: the interrupt entry point


def test_detection_above_threshold_brakes():
    """At 0.05 m/s (> 0.04) the immediate output is a stop ramped at brake_decel."""
    state, out, ev = detected(alpha=-0.5, v=0.05)
    assert state.mode is Mode.BRAKING
    assert (out.left, out.right, out.max_decel) == (0.0, 0.0, P.brake_decel)
    assert ev.from_mode is Mode.TRACKING and ev.to_mode is Mode.BRAKING
    assert ev.braked is True and ev.turn == "ccw"
    assert ev.alpha_deg == pytest.approx(math.degrees(-0.5))
    assert ev.speed_at_detection_mps == pytest.approx(0.05)


def test_detection_below_threshold_stops_abruptly():
    """At 0.03 m/s (≤ 0.04) the output is an abrupt stop at the motor's max_decel."""
    state, out, ev = detected(alpha=0.4, v=0.03)
    assert state.mode is Mode.STOPPING
    assert (out.left, out.right, out.max_decel) == (0.0, 0.0, P.max_decel)
    assert ev.braked is False and ev.turn == "cw"


def test_threshold_above_cruise_never_brakes():
    """With the threshold above cruise speed the protocol stops abruptly from cruise."""
    params = replace(P, stability_speed=0.06)
    state, out, _ = detected(v=0.05, params=params)
    assert state.mode is Mode.STOPPING and out.max_decel == params.max_decel


def test_detection_turn_target():
    """The turn target is the heading at detection ± 90°, away from the obstacle."""
    ccw, _, _ = detected(alpha=-0.2, yaw=3.0)
    cw, _, _ = detected(alpha=0.2, yaw=3.0)
    assert ccw.target_yaw == pytest.approx(wrap_angle(3.0 + math.pi / 2))
    assert cw.target_yaw == pytest.approx(3.0 - math.pi / 2)


@pytest.mark.parametrize(
    "mode", [Mode.IDLE, Mode.DONE, Mode.BRAKING, Mode.STOPPING, Mode.STOPPED, Mode.TURNING]
)
def test_detection_ignored_outside_tracking_and_detour(mode):
    """A detection in any mode but TRACKING/DETOUR changes nothing and outputs nothing."""
    state = AvoidState(mode=mode, since=0.0, alpha=0.3, turn=CW, target_yaw=1.0)
    assert on_detection(state, 1.0, pose(v=0.05), -0.5, P) == (state, None, None)


def test_detection_ignored_when_disabled():
    """With avoidance disabled, detections are ignored even while tracking."""
    state = tracking()
    assert on_detection(state, 1.0, pose(v=0.05), -0.5, replace(P, enabled=False)) == (
        state,
        None,
        None,
    )


# ---------------------------------------------------------------------------
# step: every transition


def test_idle_to_tracking_and_back_to_idle():
    """A goal starts TRACKING with forward wheels; losing the goal returns to IDLE."""
    s, out, ev = step(AvoidState(), 0.0, pose(), GOAL, P)
    assert s.mode is Mode.TRACKING and out.left > 0 and out.right > 0
    assert [(e.from_mode, e.to_mode) for e in ev] == [(Mode.IDLE, Mode.TRACKING)]
    s, out, ev = step(s, 0.1, pose(v=0.05), None, P)
    assert s.mode is Mode.IDLE and (out.left, out.right) == (0.0, 0.0)
    assert out.max_decel == P.brake_decel  # still fast: the stop must be gentle
    assert ev[0].to_mode is Mode.IDLE


def test_tracking_to_done_and_done_to_tracking():
    """Reaching the final goal gives DONE; a new goal outside the zone resumes."""
    s, out, ev = step(tracking(), 1.0, pose(x=0.995), GOAL, P)
    assert s.mode is Mode.DONE and out.reason == "done"
    assert ev[0].to_mode is Mode.DONE
    s, out, ev = step(s, 1.1, pose(x=0.995), GOAL, P)
    assert s.mode is Mode.DONE and ev == ()
    s, out, ev = step(s, 1.2, pose(x=0.995), (2.0, 0.0), P)
    assert s.mode is Mode.TRACKING and out.left > 0 and ev[0].from_mode is Mode.DONE


def test_non_final_waypoint_reached_keeps_tracking():
    """A non-final waypoint reached stops the wheels but stays TRACKING (commander moves on)."""
    s, out, ev = step(tracking(), 1.0, pose(x=0.995), GOAL, P, final=False)
    assert s.mode is Mode.TRACKING and out.reason == "reached"
    assert (out.left, out.right) == (0.0, 0.0)
    assert ev == ()


def test_braking_holds_until_still_then_stopped():
    """BRAKING keeps commanding the ramped stop while moving, then goes to STOPPED."""
    s, _, _ = detected(v=0.05)
    s2, out, ev = step(s, 1.02, pose(1.02, v=0.047), GOAL, P)
    assert s2 is s and out.max_decel == P.brake_decel and out.reason == "brake" and ev == ()
    s3, out, ev = step(s2, 1.4, pose(1.4, v=0.001), GOAL, P)
    assert s3.mode is Mode.STOPPED and s3.still_since == 1.4
    assert ev[0].from_mode is Mode.BRAKING and ev[0].braked is True


def test_stopping_to_stopped():
    """STOPPING keeps the abrupt stop until still, then goes to STOPPED."""
    s, _, _ = detected(v=0.03)
    s, out, _ = step(s, 1.01, pose(1.01, v=0.02), GOAL, P)
    assert s.mode is Mode.STOPPING and out.max_decel == P.max_decel
    s, _, ev = step(s, 1.05, pose(1.05, v=0.0), GOAL, P)
    assert s.mode is Mode.STOPPED and ev[0].from_mode is Mode.STOPPING


def test_stopped_settles_then_turns_and_computes_p_i():
    """STOPPED waits settle_s of stillness (reset by motion), then TURNING with P_I set."""
    s, _, _ = detected(alpha=-math.pi / 6, v=0.03)
    s, _, _ = step(s, 1.0, pose(1.0, x=0.01), GOAL, P)
    assert s.mode is Mode.STOPPED
    s, _, ev = step(s, 1.05, pose(1.05, x=0.01), GOAL, P)
    assert s.mode is Mode.STOPPED and ev == ()
    s, _, _ = step(s, 1.08, pose(1.08, x=0.01, v=0.01), GOAL, P)  # nudged: restart settle
    assert s.still_since == 1.08
    s, _, ev = step(s, 1.15, pose(1.15, x=0.01), GOAL, P)
    assert s.mode is Mode.STOPPED
    s, out, ev = step(s, 1.2, pose(1.2, x=0.01), GOAL, P)
    assert s.mode is Mode.TURNING
    assert (out.left, out.right) == (-0.02, 0.02)  # CCW: away from the right-front obstacle
    assert s.intermediate == pytest.approx((0.01 + 0.06, 0.12 * math.sqrt(3) / 2))
    assert ev[0].intermediate == s.intermediate and ev[0].turn == "ccw"


def _turning(alpha, yaw=0.0):
    s, _, _ = detected(alpha=alpha, v=0.03, yaw=yaw)
    s, _, _ = step(s, 1.0, pose(1.0, yaw=yaw), GOAL, P)
    s, _, _ = step(s, 2.0, pose(2.0, yaw=yaw), GOAL, P)
    assert s.mode is Mode.TURNING
    return s


def test_turning_until_within_tolerance_then_detour():
    """TURNING spins toward the target heading and hands over to DETOUR within 3°."""
    s = _turning(alpha=0.3)  # CW
    s2, out, ev = step(s, 2.1, pose(2.1, yaw=-1.0), GOAL, P)
    assert s2 is s and (out.left, out.right) == (0.02, -0.02) and ev == ()
    # Overshoot past −90° is taken back CCW.
    _, out, _ = step(s, 2.2, pose(2.2, yaw=-1.8), GOAL, P)
    assert (out.left, out.right) == (-0.02, 0.02)
    s3, out, ev = step(s, 2.3, pose(2.3, yaw=-math.pi / 2 + 0.02), GOAL, P)
    assert s3.mode is Mode.DETOUR and ev[0].from_mode is Mode.TURNING
    assert out.reason in ("detour", "rotate")


def test_detection_during_turning_is_ignored():
    """A new detection while turning on the spot changes neither state nor wheels."""
    s = _turning(alpha=-0.3)
    assert on_detection(s, 2.1, pose(2.1, yaw=0.5), 0.4, P) == (s, None, None)


def _detour(alpha=-0.3):
    s = _turning(alpha)
    s, _, _ = step(s, 3.0, pose(3.0, yaw=s.target_yaw), GOAL, P)
    assert s.mode is Mode.DETOUR
    return s


def test_detour_reached_resumes_tracking_from_here():
    """At P_I the machine returns to TRACKING and drives toward the original goal at once."""
    s = _detour()
    px, py = s.intermediate
    s2, out, ev = step(s, 4.0, pose(4.0, x=px, y=py, yaw=0.0), GOAL, P)
    assert s2.mode is Mode.TRACKING and s2.intermediate is None
    assert ev[0].reason == "intermediate reached" and ev[0].intermediate == (px, py)
    assert out.reason == "track" and out.left > 0 and out.right > 0


def test_detour_timeout():
    """If P_I is not reached within detour_timeout the machine resumes TRACKING."""
    s = _detour()
    s2, _, _ = step(s, 3.0 + P.detour_timeout - 0.1, pose(10.0, x=-1.0), GOAL, P)
    assert s2.mode is Mode.DETOUR
    s3, _, ev = step(s, 3.0 + P.detour_timeout, pose(10.0, x=-1.0), GOAL, P)
    assert s3.mode is Mode.TRACKING and ev[0].reason == "detour timeout"


def test_detection_during_detour_restarts_protocol():
    """A new detection in DETOUR restarts from there, with the new side and speed."""
    s = _detour(alpha=-0.3)
    s2, out, ev = on_detection(s, 4.0, pose(4.0, yaw=s.target_yaw, v=0.05), 0.5, P)
    assert s2.mode is Mode.BRAKING and s2.turn == CW and s2.intermediate is None
    assert ev.from_mode is Mode.DETOUR and out.max_decel == P.brake_decel
    assert s2.target_yaw == pytest.approx(wrap_angle(s.target_yaw - math.pi / 2))


def test_goal_lost_during_protocol_goes_idle():
    """Dropping the mission mid-protocol goes to IDLE and stops the wheels."""
    s = _turning(alpha=-0.3)
    s2, out, ev = step(s, 2.1, pose(2.1), None, P)
    assert s2.mode is Mode.IDLE and (out.left, out.right) == (0.0, 0.0)
    assert ev[0].from_mode is Mode.TURNING


# ---------------------------------------------------------------------------
# Properties


angles = st.floats(-math.pi / 3, math.pi / 3).filter(lambda a: abs(a) > 1e-6)


def _cross(ax, ay, bx, by):
    return ax * by - ay * bx


@given(angles, st.floats(-math.pi, math.pi))
def test_turn_points_away_from_obstacle(alpha, yaw):
    """The target heading after the turn is on the side opposite the obstacle."""
    s, _, _ = on_detection(tracking(), 0.0, pose(yaw=yaw, v=0.03), alpha, P)
    turned = wrap_angle(s.target_yaw - yaw)
    assert turned * alpha < 0
    assert abs(turned) == pytest.approx(math.pi / 2)


@given(
    angles,
    st.floats(-math.pi, math.pi),
    st.floats(-1, 1),
    st.floats(-1, 1),
    st.floats(0.03, 0.12),
)
def test_p_i_is_l1_away_and_clears_the_obstacle(alpha, yaw, x, y, d):
    """P_I is L1 from P_O, on the free side of the heading line, and at least the
    detection distance from the obstacle point."""
    turn = turn_direction(alpha)
    px, py = intermediate_waypoint(x, y, yaw + turn * math.pi / 2, alpha, P.detour_dist)
    ox, oy = x + d * math.cos(yaw + alpha), y + d * math.sin(yaw + alpha)
    assert math.hypot(px - x, py - y) == pytest.approx(P.detour_dist)
    assert math.hypot(px - ox, py - oy) >= d
    hx, hy = math.cos(yaw), math.sin(yaw)
    assert _cross(hx, hy, px - x, py - y) * _cross(hx, hy, ox - x, oy - y) < 0


# ---------------------------------------------------------------------------
# Closed loop: the paper's two scenarios with ideal kinematics and a slewing drivetrain


DT = 0.01  # the drivetrain's 100 Hz; the controller runs every other tick (50 Hz)
DETECT_RANGE = 0.06  # sensor-to-obstacle distance at which the detector fires, m


def _run(obstacle, params=P, goal=GOAL, t_end=60.0):
    """Drive from the origin along +x; fire on_detection when the obstacle comes within
    DETECT_RANGE ahead (±60°). Returns (events, trace of (t, x, y, v), drive decels)."""
    x = y = yaw = 0.0
    left = right = 0.0
    state = AvoidState()
    target = None
    events, trace, decels = [], [], []
    flagged = False
    for i in range(int(t_end / DT)):
        t = i * DT
        v, omega = forward(left, right, params.pursuit.track)
        p = Pose(t, i, x, y, yaw, v, omega)
        ox, oy = obstacle[0] - x, obstacle[1] - y
        alpha = wrap_angle(math.atan2(oy, ox) - yaw)
        near = math.hypot(ox, oy) < DETECT_RANGE and abs(alpha) < math.pi / 3
        if near and not flagged:
            state, out, ev = on_detection(state, t, p, alpha, params)
            if out is not None:
                target = out
                events.append(ev)
        flagged = near
        if i % 2 == 0:
            state, target, evs = step(state, t, p, goal, params)
            events.extend(evs)
        if state.mode is Mode.DONE:
            break
        down = target.max_decel
        nl = slew(left, target.left, 0.2, down, DT)
        nr = slew(right, target.right, 0.2, down, DT)
        v_new = forward(nl, nr, params.pursuit.track)[0]
        decels.append((abs(v), (abs(v) - abs(v_new)) / DT))
        left, right = nl, nr
        x, y, yaw = integrate_pose(x, y, yaw, *forward(left, right, params.pursuit.track), DT)
        trace.append((t, x, y, v))
    return state, events, trace, decels


@pytest.mark.parametrize(
    ("obstacle", "turn", "side"), [((0.4, -0.02), "ccw", 1.0), ((0.4, 0.02), "cw", -1.0)]
)
def test_paper_scenarios(obstacle, turn, side):
    """Scenario 1 (obstacle right-front) turns CCW with P_I to the left, scenario 2
    (left-front) turns CW with P_I to the right; both reach the goal, never nearer the
    obstacle than the detection range minus the braking run, and never decelerate faster
    than brake_decel while above the stability speed."""
    state, events, trace, decels = _run(obstacle)
    assert state.mode is Mode.DONE
    first = next(e for e in events if e.reason == "obstacle")
    assert first.turn == turn and first.braked is True
    p_i = next(e.intermediate for e in events if e.to_mode is Mode.TURNING)
    assert side * p_i[1] > 0.05
    closest = min(math.hypot(x - obstacle[0], y - obstacle[1]) for _, x, y, _ in trace)
    assert closest > 0.045
    assert all(a <= P.brake_decel + 1e-9 for v, a in decels if v > P.stability_speed)
    modes = [e.to_mode for e in events]
    for m in (Mode.BRAKING, Mode.STOPPED, Mode.TURNING, Mode.DETOUR, Mode.TRACKING):
        assert m in modes


def test_no_braking_means_abrupt_stop_from_cruise():
    """With the stability threshold above cruise, the stop from 0.05 m/s uses the motor's
    2 m/s²: the deceleration the simulated ball tumbles at (sim.tumble_decel_mps2)."""
    params = replace(P, stability_speed=0.06)
    _, events, _, decels = _run((0.4, -0.02), params=params, t_end=12.0)
    first = next(e for e in events if e.reason == "obstacle")
    assert first.braked is False
    fast = [a for v, a in decels if v > 0.045]
    assert max(fast) > VirgoConfig().sim.tumble_decel_mps2


@settings(max_examples=15, deadline=None)
@given(st.floats(0.25, 0.6), st.floats(-0.03, 0.03).filter(lambda b: abs(b) > 0.002))
def test_random_obstacles_are_avoided(ox, oy):
    """Obstacles placed near the path anywhere ahead: the robot turns away from their
    side, keeps clear of them and still reaches the goal."""
    state, events, trace, _ = _run((ox, oy), t_end=80.0)
    assert state.mode is Mode.DONE
    first = next(e for e in events if e.reason == "obstacle")
    assert first.turn == ("ccw" if oy < 0 else "cw")
    closest = min(math.hypot(x - ox, y - oy) for _, x, y, _ in trace)
    assert closest > 0.045
