"""The ball's physics step (`virgort.sim.ball.step_ball`) as a literal table: motor limits,
the tumble law on either side of the stability threshold, the watchdog brake, and pose
integration."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from virgort.config import VirgoConfig
from virgort.sim.ball import BallParams, BallState, Drive, Tumble, step_ball

DT = 0.005  # the default 200 Hz physics step
INF = math.inf
# Literal limits close to the defaults: accel 2 m/s² is 0.01 m/s per step; the watchdog
# brake 0.3 m/s² is 0.0015 m/s per step; tumbling needs > 0.045 m/s and > 0.5 m/s².
P = BallParams(track_m=0.03, max_wheel_mps=0.0625, motor_accel_mps2=2.0, watchdog=True,
               watchdog_s=0.2, watchdog_decel_mps2=0.3, tumble_speed_mps=0.045,
               tumble_decel_mps2=0.5)


def ball(left: float = 0.0, right: float | None = None, *, stopped: bool = False,
         tumbled: bool = False) -> BallState:
    right = left if right is None else right
    return BallState(0.0, 0.0, 0.0, left, right, 0.5 * (left + right),
                     (right - left) / P.track_m, stopped, tumbled)


# name, state, drive (left, right, age_s, commanded), params, then the expected wheels
# (left, right), watchdog_stopped, tumbled and Tumble(speed, decel) or None.
CASES = [
    ("motors accelerate at their limit", ball(0.0), (0.05, 0.05, 0.0, True), P,
     (0.01, 0.01), False, False, None),
    ("a target within one step is reached", ball(0.048), (0.05, 0.05, 0.0, True), P,
     (0.05, 0.05), False, False, None),
    ("targets saturate at the top wheel speed", ball(0.06), (0.2, 0.2, 0.0, True), P,
     (0.0625, 0.0625), False, False, None),
    ("reverse targets saturate too", ball(-0.06, -0.055), (-1.0, -0.3, 0.0, True), P,
     (-0.0625, -0.0625), False, False, None),
    ("below the stability speed a hard stop is safe", ball(0.04), (0.0, 0.0, 0.0, True), P,
     (0.03, 0.03), False, False, None),
    ("above it a hard stop tumbles", ball(0.05), (0.0, 0.0, 0.0, True), P,
     (0.0, 0.0), False, True, Tumble(0.05, 2.0)),
    ("above it a gentle slowdown does not", ball(0.05), (0.048, 0.048, 0.0, True), P,
     (0.048, 0.048), False, False, None),
    ("above it a slowdown past the decel limit tumbles", ball(0.05), (0.047, 0.047, 0.0, True),
     P, (0.0, 0.0), False, True, Tumble(0.05, 0.6)),
    ("speeding up fast above it is safe", ball(0.05, 0.05), (0.0625, 0.0625, 0.0, True), P,
     (0.0600, 0.0600), False, False, None),
    ("the watchdog stops a fast ball by braking, not tumbling", ball(0.05),
     (0.05, 0.05, 0.25, True), P, (0.0485, 0.0485), True, False, None),
    ("the watchdog stops a slow ball at the motors' rate", ball(0.03),
     (0.03, 0.03, 0.25, True), P, (0.02, 0.02), True, False, None),
    ("the watchdog latches on a ball at rest", ball(0.0), (0.03, 0.03, 0.21, True), P,
     (0.0, 0.0), True, False, None),
    ("a command exactly watchdog_s old still drives", ball(0.0), (0.03, 0.03, 0.2, True), P,
     (0.01, 0.01), False, False, None),
    ("a fresh command releases the watchdog", ball(0.0, stopped=True),
     (0.03, 0.03, 0.0, True), P, (0.01, 0.01), False, False, None),
    ("with the watchdog off an old command still drives", ball(0.0),
     (0.03, 0.03, INF, True), replace(P, watchdog=False), (0.01, 0.01), False, False, None),
    ("before any command the wheels rest and no stop is reported", ball(0.0),
     (0.0, 0.0, INF, False), P, (0.0, 0.0), False, False, None),
    ("a tumbled ball lies still whatever it is told", ball(0.05, tumbled=True),
     (0.05, 0.05, 0.0, True), P, (0.0, 0.0), False, True, None),
]


@pytest.mark.parametrize(
    ("state", "drive", "params", "wheels", "stopped", "tumbled", "event"),
    [pytest.param(*row[1:], id=row[0]) for row in CASES],
)
def test_step_table(state: BallState, drive: tuple[float, float, float, bool],
                    params: BallParams, wheels: tuple[float, float], stopped: bool,
                    tumbled: bool, event: Tumble | None) -> None:
    """Each row: one step from `state` under `drive` gives these wheel speeds, watchdog
    state, tumble flag and tumble event."""
    new, ev = step_ball(state, Drive(*drive), DT, params)
    assert (new.left, new.right) == pytest.approx(wheels, abs=1e-12)
    assert new.v == pytest.approx(0.5 * (wheels[0] + wheels[1]), abs=1e-12)
    assert new.omega == pytest.approx((wheels[1] - wheels[0]) / params.track_m, abs=1e-9)
    assert new.watchdog_stopped is stopped
    assert new.tumbled is tumbled
    if event is None:
        assert ev is None
    else:
        assert ev is not None
        assert ev.speed_mps == pytest.approx(event.speed_mps, abs=1e-12)
        assert ev.decel_mps2 == pytest.approx(event.decel_mps2, rel=1e-9)
    if tumbled:  # a fallen ball does not move on
        assert (new.x, new.y, new.yaw) == (state.x, state.y, state.yaw)


def test_pose_straight_and_midpoint_arc() -> None:
    """Straight: x advances by v·dt. Turning: the chord at the mid-step heading."""
    s = BallState(1.0, 2.0, 0.5, 0.05, 0.05, 0.05, 0.0)
    new, _ = step_ball(s, Drive(0.05, 0.05, 0.0, True), DT, P)
    assert (new.x, new.y, new.yaw) == pytest.approx(
        (1.0 + 0.05 * DT * math.cos(0.5), 2.0 + 0.05 * DT * math.sin(0.5), 0.5), abs=1e-15)
    s = BallState(0.0, 0.0, 0.0, 0.02, 0.04, 0.03, 0.02 / P.track_m)
    new, _ = step_ball(s, Drive(0.02, 0.04, 0.0, True), DT, P)
    omega = 0.02 / 0.03
    mid = 0.5 * omega * DT
    assert new.omega == pytest.approx(omega)
    assert (new.x, new.y, new.yaw) == pytest.approx(
        (0.03 * DT * math.cos(mid), 0.03 * DT * math.sin(mid), omega * DT), abs=1e-15)


def test_spin_in_place_and_yaw_stays_in_range() -> None:
    """Opposite wheels turn the ball on the spot; yaw wraps into [−π, π]."""
    s = BallState(0.3, 0.4, math.pi - 1e-4, -0.03, 0.03, 0.0, 2.0)
    new, _ = step_ball(s, Drive(-0.03, 0.03, 0.0, True), DT, P)
    assert (new.x, new.y) == (0.3, 0.4)
    assert new.yaw == pytest.approx(math.pi - 1e-4 + 2.0 * DT - math.tau)
    assert -math.pi <= new.yaw <= math.pi


def test_at_rest_nothing_moves() -> None:
    """With both wheels at zero the pose is left exactly as it was."""
    s = BallState(0.1, -0.2, 1.0)
    new, ev = step_ball(s, Drive(0.0, 0.0, 0.0, True), DT, P)
    assert new == s and ev is None


def test_params_from_config_are_the_plants_keys() -> None:
    """`BallParams.from_config` reads the robot's geometry and the sim's laws."""
    cfg = VirgoConfig()
    p = BallParams.from_config(cfg)
    assert p.track_m == cfg.robot.track_m
    assert p.max_wheel_mps == cfg.robot.max_wheel_speed_mps
    assert p.tumble_speed_mps == cfg.sim.tumble_speed_mps
    assert p.tumble_decel_mps2 == cfg.sim.tumble_decel_mps2
    assert p.watchdog_s == cfg.sim.watchdog_s
    assert p.watchdog_decel_mps2 == cfg.sim.watchdog_decel_mps2
    assert p.motor_accel_mps2 == cfg.sim.motor_accel_mps2
    assert p.watchdog is cfg.sim.watchdog
