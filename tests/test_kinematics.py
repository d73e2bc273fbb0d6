"""Differential-drive kinematics: literal tables and properties."""

from __future__ import annotations

import math

import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from virgort.control.kinematics import (
    forward,
    integrate_pose,
    inverse,
    saturate,
    slew,
    wrap_angle,
)

TRACK = 0.03
speeds = st.floats(-0.1, 0.1, allow_nan=False)
rates = st.floats(0.01, 5.0)


@pytest.mark.parametrize(
    ("v", "omega", "ratio", "left", "right"),
    [
        (0.05, 1.0, 1.0, 0.035, 0.065),
        (0.0, 2.0, 1.0, -0.03, 0.03),
        (0.05, 0.0, 0.5, 0.1, 0.1),
        (-0.02, -1.0, 1.0, -0.005, -0.035),
    ],
)
def test_inverse_table(v, omega, ratio, left, right):
    """Body speeds map to the hand-computed wheel speeds (track 3 cm, shell ratio)."""
    assert inverse(v, omega, TRACK, ratio) == pytest.approx((left, right), abs=1e-12)


@pytest.mark.parametrize(
    ("left", "right", "ratio", "v", "omega"),
    [
        (0.035, 0.065, 1.0, 0.05, 1.0),
        (0.02, -0.02, 1.0, 0.0, -4.0 / 3.0),
        (0.1, 0.1, 0.5, 0.05, 0.0),
    ],
)
def test_forward_table(left, right, ratio, v, omega):
    """Wheel speeds map to the hand-computed body speeds."""
    assert forward(left, right, TRACK, ratio) == pytest.approx((v, omega), abs=1e-12)


@given(speeds, st.floats(-5, 5), st.floats(0.5, 2.0))
def test_forward_inverts_inverse(v, omega, ratio):
    """forward(inverse(v, ω)) gives back (v, ω) for any shell ratio."""
    left, right = inverse(v, omega, TRACK, ratio)
    assert forward(left, right, TRACK, ratio) == pytest.approx((v, omega), abs=1e-9)


R_QUARTER = 0.2 / math.pi


@pytest.mark.parametrize(
    ("start", "v", "omega", "dt", "end"),
    [
        ((0.0, 0.0, 0.0), 0.1, 0.0, 2.0, (0.2, 0.0, 0.0)),
        ((1.0, 2.0, math.pi / 2), 0.5, 0.0, 2.0, (1.0, 3.0, math.pi / 2)),
        ((0.0, 0.0, 0.0), 0.1, math.pi / 2, 1.0, (R_QUARTER, R_QUARTER, math.pi / 2)),
        ((0.0, 0.0, 0.0), 0.1, -math.pi, 1.0, (0.0, -0.2 / math.pi, math.pi)),
        ((0.0, 0.0, 0.0), 0.0, 1.0, 1.0, (0.0, 0.0, 1.0)),
    ],
)
def test_integrate_pose_table(start, v, omega, dt, end):
    """Straight lines, a quarter and a half circle, and a spin land where hand-computed."""
    assert integrate_pose(*start, v, omega, dt) == pytest.approx(end, abs=1e-12)


@given(
    st.floats(-1, 1),
    st.floats(-1, 1),
    st.floats(-3, 3),
    speeds,
    st.floats(-5, 5),
    st.floats(0.0, 0.5),
)
def test_integrate_pose_splits(x, y, yaw, v, omega, dt):
    """Two half steps equal one full step: the arc is exact, not an approximation."""
    one = integrate_pose(x, y, yaw, v, omega, dt)
    half = integrate_pose(*integrate_pose(x, y, yaw, v, omega, dt / 2), v, omega, dt / 2)
    assert one[:2] == pytest.approx(half[:2], abs=1e-9)
    assert wrap_angle(one[2] - half[2]) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize(
    ("left", "right", "limit", "out"),
    [
        (0.1, 0.05, 0.0623, (0.0623, 0.03115)),
        (-0.08, 0.04, 0.04, (-0.04, 0.02)),
        (0.03, 0.02, 0.05, (0.03, 0.02)),
    ],
)
def test_saturate_table(left, right, limit, out):
    """Saturation scales both wheels by the same factor, or leaves them alone."""
    assert saturate(left, right, limit) == pytest.approx(out, abs=1e-12)


@given(speeds, speeds, st.floats(0.001, 0.1))
def test_saturate_keeps_ratio(left, right, limit):
    """After saturation no wheel exceeds the limit and the wheel ratio is unchanged."""
    sl, sr = saturate(left, right, limit)
    assert max(abs(sl), abs(sr)) <= limit + 1e-15
    assert sl * right == pytest.approx(sr * left, abs=1e-12)


@pytest.mark.parametrize(
    ("current", "target", "up", "down", "dt", "out"),
    [
        (0.0, 0.05, 0.2, 2.0, 0.1, 0.02),  # accelerate at max_up
        (0.05, 0.0, 0.2, 2.0, 0.01, 0.03),  # decelerate at max_down
        (0.05, 0.0, 0.2, 2.0, 0.1, 0.0),  # reaches target within dt
        (0.05, -0.05, 0.2, 2.0, 0.03, -0.001),  # reversal: 25 ms down, 5 ms up
        (0.01, 0.02, 0.2, 2.0, 0.01, 0.012),
        (-0.03, -0.05, 0.2, 2.0, 0.01, -0.032),  # backwards gaining magnitude: max_up
        (-0.03, 0.0, 0.2, 0.15, 0.1, -0.015),  # backwards losing magnitude: max_down
        (0.05, 0.05, 0.2, 2.0, 0.01, 0.05),
        (0.05, 0.0, 0.2, 2.0, 0.0, 0.05),  # no time, no change
    ],
)
def test_slew_table(current, target, up, down, dt, out):
    """The rate limiter uses max_up to gain magnitude and max_down to lose it."""
    assert slew(current, target, up, down, dt) == pytest.approx(out, abs=1e-12)


@given(speeds, speeds, rates, rates, st.floats(0.0, 0.2))
@example(current=-5e-324, target=-0.0625, up=1.0, down=0.25, dt=0.125)  # product underflow
def test_slew_splits_and_bounds(current, target, up, down, dt):
    """Two half steps equal one step; the result lies between current and target and
    moves no faster than the larger limit allows."""
    one = slew(current, target, up, down, dt)
    two = slew(slew(current, target, up, down, dt / 2), target, up, down, dt / 2)
    assert one == pytest.approx(two, abs=1e-12)
    assert min(current, target) - 1e-15 <= one <= max(current, target) + 1e-15
    assert abs(one - current) <= max(up, down) * dt + 1e-12


@pytest.mark.parametrize(
    ("a", "out"),
    [
        (3 * math.pi / 2, -math.pi / 2),
        (-math.pi, math.pi),
        (math.pi, math.pi),
        (7.0, 7.0 - 2 * math.pi),
        (-0.5, -0.5),
        (4 * math.pi, 0.0),
    ],
)
def test_wrap_angle_table(a, out):
    """Angles fold into (−π, π]."""
    assert wrap_angle(a) == pytest.approx(out, abs=1e-12)


@given(st.floats(-100, 100))
def test_wrap_angle_range(a):
    """wrap_angle lands in (−π, π] and differs from its input by whole turns."""
    w = wrap_angle(a)
    assert -math.pi < w <= math.pi
    turns = (a - w) / (2 * math.pi)
    assert turns == pytest.approx(round(turns), abs=1e-9)
