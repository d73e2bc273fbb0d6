"""Pure pursuit with regulation: literal tables, properties and a closed loop."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from virgort.config import VirgoConfig, with_overrides
from virgort.control.kinematics import integrate_pose
from virgort.control.pure_pursuit import (
    PursuitParams,
    arc_miss,
    bearing,
    curvature,
    lookahead,
    pursue,
    regulated_speed,
    wheel_speeds,
)
from virgort.errors import ConfigError
from virgort.messages import Pose

P = PursuitParams()


def pose(x=0.0, y=0.0, yaw=0.0):
    return Pose(t=0.0, seq=0, x=x, y=y, yaw=yaw)


@pytest.mark.parametrize(
    ("d", "out"), [(0.05, 0.12), (0.12, 0.12), (0.2, 0.2), (0.3, 0.3), (0.5, 0.3)]
)
def test_lookahead_table(d, out):
    """L is the distance clamped to [L1 = 0.12, L2 = 0.30]."""
    assert lookahead(d, 0.12, 0.30) == out


@pytest.mark.parametrize(
    ("theta", "look", "kappa"),
    [
        (math.pi / 6, 0.12, 2 * 0.5 / 0.12),
        (0.0, 0.2, 0.0),
        (-math.pi / 2, 0.3, -2 / 0.3),
        (math.pi / 2, 0.12, 2 / 0.12),
    ],
)
def test_curvature_table(theta, look, kappa):
    """κ = 2 sin θ / L, signed: positive curves left."""
    assert curvature(theta, look) == pytest.approx(kappa, rel=1e-12)


@pytest.mark.parametrize(
    ("x", "y", "yaw", "tx", "ty", "theta"),
    [
        (0, 0, 0, 1, 1, math.pi / 4),
        (0, 0, math.pi / 2, 1, 0, -math.pi / 2),
        (1, 1, math.pi, 0, 1, 0.0),
        (0, 0, 0, -1, 0, math.pi),
    ],
)
def test_bearing_table(x, y, yaw, tx, ty, theta):
    """The target's bearing is measured from the heading, CCW positive."""
    assert bearing(x, y, yaw, tx, ty) == pytest.approx(theta, abs=1e-12)


@pytest.mark.parametrize(
    ("kappa", "remaining", "v"),
    [
        (5.0, math.inf, 0.05),  # r = 0.2 m ≥ 0.1 m: cruise
        (20.0, math.inf, 0.025),  # r = 0.05 m: half
        (-20.0, math.inf, 0.025),  # sign does not matter
        (100.0, math.inf, 0.01),  # r = 0.01 m → 0.005, floored at min_speed
        (0.0, 0.04, 0.025),  # half-way through the approach ramp
        (0.0, 0.004, 0.01),  # ramp → 0.0025, floored
        (20.0, 0.04, 0.0125),  # both regulations multiply
    ],
)
def test_regulated_speed_table(kappa, remaining, v):
    """Speed drops by r/r_min on tight arcs and d/approach near the end, floored."""
    got = regulated_speed(kappa, 0.05, 0.10, 0.01, remaining, 0.08)
    assert got == pytest.approx(v, rel=1e-12)


@pytest.mark.parametrize(
    ("v", "kappa", "out"),
    [
        (0.05, 10.0, (0.0425, 0.0575)),
        (0.05, 0.0, (0.05, 0.05)),
        (0.05, 40.0, (0.02 * 0.0623 / 0.08, 0.0623)),  # right wheel saturates
        (0.05, -100.0 / 3.0, (0.0623, 0.025 * 0.0623 / 0.075)),  # left wheel saturates
    ],
)
def test_wheel_speeds_table(v, kappa, out):
    """Wheels are v(1 ∓ κ·track/2), scaled together at the 0.0623 m/s motor limit."""
    assert wheel_speeds(v, kappa, 0.03, 0.0623) == pytest.approx(out, abs=1e-12)


def test_pursue_straight_ahead():
    """A target dead ahead gives equal wheels at cruise speed."""
    out = pursue(pose(), (0.5, 0.0), P)
    assert (out.left, out.right, out.curvature) == pytest.approx((0.05, 0.05, 0.0))
    assert not out.reached and not out.rotating


def test_pursue_arc_hand_computed():
    """Target at (0.2, 0.2): L = 0.2828, κ = 5 /m, wheels 0.05·(1 ∓ 0.075)."""
    out = pursue(pose(), (0.2, 0.2), P)
    assert out.curvature == pytest.approx(5.0, rel=1e-9)
    assert (out.left, out.right) == pytest.approx((0.04625, 0.05375), abs=1e-12)
    assert out.omega == pytest.approx(0.25, rel=1e-9)


def test_pursue_reached_in_zone():
    """Inside the waypoint zone the robot stops and reports reached."""
    out = pursue(pose(), (0.01, 0.01), P)
    assert out.reached and (out.left, out.right) == (0.0, 0.0)


def test_pursue_rotates_when_target_behind():
    """A target behind-left gives a CCW spin on the spot at turn_wheel_speed."""
    out = pursue(pose(), (-0.5, 0.01), P)
    assert out.rotating and out.v == 0.0
    assert (out.left, out.right) == (-0.02, 0.02)
    right_side = pursue(pose(), (-0.5, -0.01), P)
    assert (right_side.left, right_side.right) == (0.02, -0.02)


def test_pursue_final_approach_only_when_final():
    """The approach ramp slows a final waypoint but not an intermediate one."""
    final = pursue(pose(), (0.04, 0.0), P, final=True)
    through = pursue(pose(), (0.04, 0.0), P, final=False)
    assert final.v == pytest.approx(0.025)
    assert through.v == pytest.approx(0.05)


def test_params_from_config_and_validation():
    """from_config maps units (deg → rad, rpm → m/s); nonsense raises ConfigError naming
    the key, from the config or (for what the config does not check) from the law."""
    cfg = VirgoConfig()
    p = PursuitParams.from_config(cfg.controller, cfg.robot, cfg.drivetrain)
    assert p.rotate_in_place == pytest.approx(math.pi / 2)
    assert p.max_wheel_speed == pytest.approx(119 / 60 * math.pi * 0.01)
    assert p.lookahead_min == 0.12
    # Ranges and L2 ≥ L1 are the config's to check (one place, as in Nav2) ...
    with pytest.raises(ConfigError) as err:
        with_overrides(cfg, ["controller.lookahead_min_m=0.3", "controller.lookahead_max_m=0.2"])
    assert err.value.field == "controller.lookahead_max_m"
    with pytest.raises(ConfigError) as err:
        with_overrides(cfg, ["robot.track_m=-0.01"])
    assert err.value.field == "robot.track_m"
    # ... the law checks only what the config does not.
    with pytest.raises(ConfigError) as err:
        PursuitParams(min_speed=0.1, cruise_speed=0.05)
    assert err.value.field == "min_speed"


coords = st.floats(-2.0, 2.0, allow_nan=False)


@given(
    coords,
    coords,
    st.floats(-math.pi, math.pi),
    coords,
    coords,
    st.floats(0.005, 0.2),
    st.floats(0.01, 0.1),
    st.floats(0.5, 1.5),
    st.booleans(),
)
def test_pursue_respects_wheel_limit_and_curvature(x, y, yaw, tx, ty, cruise, vmax, ratio, final):
    """pursue never exceeds the wheel speed limit, and when it drives (not spinning) the
    path's curvature ω/v equals the law's κ even after saturation."""
    params = PursuitParams(
        cruise_speed=cruise,
        max_wheel_speed=vmax,
        min_speed=min(0.01, cruise),
        shell_ratio=ratio,
    )
    out = pursue(pose(x, y, yaw), (tx, ty), params, final)
    assert max(abs(out.left), abs(out.right)) <= vmax + 1e-12
    if not out.reached and not out.rotating:
        assert out.v > 0.0
        assert out.omega / out.v == pytest.approx(out.curvature, rel=1e-9, abs=1e-9)


def _drive_to(target, start, params, steps=3000, dt=0.02):
    x, y, yaw = start
    for i in range(steps):
        out = pursue(Pose(i * dt, i, x, y, yaw), target, params)
        if out.reached:
            return i * dt, (x, y)
        x, y, yaw = integrate_pose(x, y, yaw, out.v, out.omega, dt)
    return None, (x, y)


@pytest.mark.parametrize(
    "target",
    [(1.0, 0.0), (0.3, 0.3), (0.05, 0.05), (-0.4, 0.1), (0.0, -0.5), (0.02, 0.1)],
)
def test_closed_loop_reaches_targets(target):
    """With ideal wheels the law reaches targets ahead, beside, behind and close by
    (L ≥ L1 must not make it orbit a near waypoint) at 50 Hz within 60 s."""
    t, (x, y) = _drive_to(target, (0.0, 0.0, 0.0), P)
    assert t is not None, f"never reached {target}, ended at ({x:.3f}, {y:.3f})"
    assert math.hypot(target[0] - x, target[1] - y) <= P.waypoint_zone


@pytest.mark.parametrize(
    ("d", "theta", "look", "miss"),
    [
        (0.06, math.pi / 2, 0.12, 0.06),  # target at the centre of the r = 6 cm circle
        (0.12, 0.7, 0.12, 0.0),  # at L the arc passes through it
        (0.05, 0.0, 0.12, 0.0),  # straight ahead: the line hits it
        (0.08, math.pi / 6, 0.12, 0.12 - math.sqrt(0.0144 - 0.08 * 0.04)),  # R = 0.12
    ],
)
def test_arc_miss_table(d, theta, look, miss):
    """The L1 arc misses a nearer target by R − √(R² − d(L − d))."""
    assert arc_miss(d, theta, look) == pytest.approx(miss, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.floats(-0.6, 0.6), st.floats(-0.6, 0.6), st.floats(-math.pi, math.pi))
def test_closed_loop_reaches_random_targets(tx, ty, yaw):
    """From any heading, any target within 0.85 m is reached (no orbit, no stall)."""
    t, (x, y) = _drive_to((tx, ty), (0.0, 0.0, yaw), P)
    assert t is not None, f"never reached ({tx:.3f}, {ty:.3f}), ended at ({x:.3f}, {y:.3f})"
    assert math.hypot(tx - x, ty - y) <= P.waypoint_zone
