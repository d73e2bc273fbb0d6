"""The simulated world: kinematics, motor limits, tumble, watchdog, contacts, magnetometer."""

from __future__ import annotations

import math

import numpy as np
import pytest

from virgort.config import VirgoConfig, with_overrides
from virgort.sim.world import (
    UT,
    Box,
    LawFieldModel,
    SimWorld,
    TabulatedFieldModel,
    Wall,
    make_field_model,
    nearest_point,
)

QUIET = {"sim": {"mag_noise_ut": 0.0, "yaw_noise_deg": 0.0, "pose_noise_m": 0.0}}


def cfg_with(**sections: dict) -> VirgoConfig:
    data: dict = {"sim": dict(QUIET["sim"])}
    for name, values in sections.items():
        data.setdefault(name, {}).update(values)
    return with_overrides(VirgoConfig(), data)


def drive(world: SimWorld, rid: str, left: float, right: float, seconds: float) -> None:
    """Hold a wheel command for `seconds`, re-sent every 50 ms like a live controller."""
    end = world.t + seconds
    while world.t < end - 1e-9:
        world.command(rid, left, right)
        world.advance_to(min(world.t + 0.05, end))


# -- kinematics and motor limits ------------------------------------------------


def test_straight_line_speed_and_distance():
    """Equal wheel speeds move the shell straight at that speed (less the short ramp)."""
    w = SimWorld(cfg_with(), [], 1)
    r = w.add_robot("r1", 0.0, 0.0, 0.0)
    drive(w, "r1", 0.04, 0.04, 2.0)
    ramp_loss = 0.04**2 / (2 * w.cfg.sim.motor_accel_mps2)
    assert r.v == pytest.approx(0.04)
    assert r.x == pytest.approx(0.08 - ramp_loss, abs=2e-4)
    assert abs(r.y) < 1e-9 and abs(r.yaw) < 1e-9
    assert r.path_length_m == pytest.approx(r.x, rel=1e-9)


@pytest.mark.parametrize(
    ("left", "right", "omega"),
    [(-0.02, 0.02, 0.04 / 0.03), (0.02, -0.02, -0.04 / 0.03), (0.0, 0.03, 0.03 / 0.03)],
)
def test_turning_rate_is_differential_drive(left, right, omega):
    """ω = (right − left) / track, sign CCW-positive."""
    w = SimWorld(cfg_with(), [], 1)
    r = w.add_robot("r1", 0.0, 0.0, 0.0)
    drive(w, "r1", left, right, 0.5)
    assert r.omega == pytest.approx(omega)
    assert r.v == pytest.approx((left + right) / 2)


def test_arc_radius_matches_wheel_ratio():
    """Unequal wheels drive a circle of radius (track/2)·(vr+vl)/(vr−vl) about a fixed centre."""
    w = SimWorld(cfg_with(), [], 1)
    r = w.add_robot("r1", 0.0, 0.0, 0.0)
    drive(w, "r1", 0.03, 0.04, 0.2)  # past the ramp
    radius = 0.015 * 0.07 / 0.01
    cx, cy = r.x - radius * math.sin(r.yaw), r.y + radius * math.cos(r.yaw)
    for _ in range(10):
        drive(w, "r1", 0.03, 0.04, 0.5)
        assert math.hypot(r.x - cx, r.y - cy) == pytest.approx(radius, rel=1e-3)


def test_wheel_speed_limited_by_motor():
    """A target beyond the motor's limit gives the motor's top speed (≈ 0.062 m/s)."""
    w = SimWorld(cfg_with(), [], 1)
    r = w.add_robot("r1", 0.0, 0.0, 0.0)
    drive(w, "r1", -0.5, 0.5, 0.5)
    top = w.cfg.robot.max_wheel_speed_mps
    assert top == pytest.approx(0.0623, abs=1e-3)
    assert r.left == pytest.approx(-top) and r.right == pytest.approx(top)


def test_wheel_acceleration_limited_by_motor():
    """Each physics step changes a wheel's speed by at most motor_accel · dt."""
    cfg = cfg_with(sim={"motor_accel_mps2": 0.5})
    w = SimWorld(cfg, [], 1)
    r = w.add_robot("r1", 0.0, 0.0, 0.0)
    w.command("r1", 0.06, 0.06)
    speeds = []
    for _ in range(10):
        w.step()
        speeds.append(r.left)
    assert np.allclose(np.diff([0.0, *speeds]), 0.5 * w.dt)


# -- tumble ------------------------------------------------------------------------


def tumble_run(cruise: float, *, ramp_mps2: float | None) -> SimWorld:
    w = SimWorld(cfg_with(), [], 1)
    w.add_robot("r1", 0.0, 0.0, 0.0)
    drive(w, "r1", cruise, cruise, 1.0)
    if ramp_mps2 is None:
        drive(w, "r1", 0.0, 0.0, 0.5)
    else:
        speed = cruise
        while speed > 0:
            speed = max(0.0, speed - ramp_mps2 * w.dt)
            w.command("r1", speed, speed)
            w.step()
        drive(w, "r1", 0.0, 0.0, 0.3)
    return w


def test_abrupt_stop_from_fast_tumbles():
    """An abrupt stop from 0.06 m/s (above the ball's 0.045 m/s) tumbles it and stops it."""
    w = tumble_run(0.06, ramp_mps2=None)
    r = w.robots["r1"]
    assert r.tumbled
    assert r.tumble.speed_mps == pytest.approx(0.06)
    assert r.tumble.decel_mps2 > w.cfg.sim.tumble_decel_mps2
    x = r.x
    drive(w, "r1", 0.04, 0.04, 0.5)  # a tumbled ball no longer drives
    assert r.x == x
    st = w.status(r)
    assert st.tumbled and "tumbled" in st.faults and st.counters["tumbles"] == 1


def test_gentle_ramp_from_fast_does_not_tumble():
    """Braking at 0.15 m/s² from 0.06 m/s stops the ball without a tumble."""
    w = tumble_run(0.06, ramp_mps2=0.15)
    r = w.robots["r1"]
    assert not r.tumbled and r.v == 0.0


def test_abrupt_stop_from_slow_does_not_tumble():
    """An abrupt stop from 0.03 m/s (below the stability speed) is safe."""
    w = tumble_run(0.03, ramp_mps2=None)
    assert not w.robots["r1"].tumbled


# -- watchdog -------------------------------------------------------------------------


def test_watchdog_stops_wheels_without_commands():
    """No command for watchdog_s: the wheels stop and the status says so; a command resumes."""
    w = SimWorld(cfg_with(), [], 1)
    r = w.add_robot("r1", 0.0, 0.0, 0.0)
    w.command("r1", 0.03, 0.03)
    w.advance_to(0.15)
    assert r.v == pytest.approx(0.03) and not r.watchdog_stopped
    w.advance_to(0.5)
    assert r.v == 0.0 and r.watchdog_stopped
    assert w.status(r).watchdog_stopped and r.watchdog_trips == 1
    w.command("r1", 0.03, 0.03)
    w.advance_to(0.6)
    assert r.v == pytest.approx(0.03) and not r.watchdog_stopped


def test_watchdog_quiet_with_regular_commands():
    """Commands every 100 ms (< 200 ms) never trip the watchdog."""
    w = SimWorld(cfg_with(), [], 1)
    r = w.add_robot("r1", 0.0, 0.0, 0.0)
    for i in range(30):
        w.command("r1", 0.03, 0.03)
        w.advance_to((i + 1) * 0.1)
    assert r.watchdog_trips == 0 and r.v == pytest.approx(0.03)


# -- contacts --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "obstacle",
    [Box(0.3, 0.0, 0.08, 0.3), Wall(0.25, 0.0, math.pi / 2), Wall(0.25, 0.0, 1.2, 0.2)],
)
def test_driving_into_an_obstacle_is_one_contact_without_penetration(obstacle):
    """Pushing against an obstacle counts one contact, clearance 0, the shell never enters."""
    w = SimWorld(cfg_with(), [obstacle], 1)
    r = w.add_robot("r1", 0.0, 0.0, 0.0)
    for _ in range(120):
        drive(w, "r1", 0.04, 0.04, 0.05)
        assert nearest_point(obstacle, r.x, r.y)[2] >= w.radius - 1e-6
    assert r.contacts == 1 and r.contact
    assert r.min_clearance_m == pytest.approx(0.0, abs=1e-4)


def test_near_miss_reports_clearance_and_no_contact():
    """Passing 1 cm from a box: no contact, minimum clearance ≈ 1 cm."""
    box = Box(0.3, -(0.04 + 0.03 + 0.01), 0.08, 0.0)
    w = SimWorld(cfg_with(), [box], 1)
    r = w.add_robot("r1", 0.0, 0.0, 0.0)
    drive(w, "r1", 0.04, 0.04, 15.0)
    assert r.contacts == 0
    assert r.min_clearance_m == pytest.approx(0.01, abs=1e-4)


def test_robots_collide_with_each_other():
    """Two robots driving head-on touch (one contact each) and never overlap."""
    w = SimWorld(cfg_with(), [], 1)
    a = w.add_robot("a", 0.0, 0.0, 0.0)
    b = w.add_robot("b", 0.3, 0.005, math.pi)
    for _ in range(100):
        w.command("a", 0.04, 0.04)
        w.command("b", 0.04, 0.04)
        w.advance_to(w.t + 0.05)
        assert math.hypot(a.x - b.x, a.y - b.y) >= 2 * w.radius - 1e-6
    assert a.contacts == 1 and b.contacts == 1


# -- magnetometer ----------------------------------------------------------------------


@pytest.mark.parametrize("yaw_deg", [0.0, 30.0, 90.0, -135.0, 180.0])
def test_earth_field_rotates_into_body_frame(yaw_deg):
    """With nothing around, the body-frame field is the Earth field turned by −yaw."""
    w = SimWorld(cfg_with(), [], 1)
    r = w.add_robot("r1", 0.0, 0.0, math.radians(yaw_deg))
    s = w.sample_mag(r)
    ex, ey, ez = (c * UT for c in w.cfg.sim.earth_field_ut)
    yaw = math.radians(yaw_deg)
    assert s.bx == pytest.approx(math.cos(yaw) * ex + math.sin(yaw) * ey, abs=1e-12)
    assert s.by == pytest.approx(-math.sin(yaw) * ex + math.cos(yaw) * ey, abs=1e-12)
    assert s.bz == pytest.approx(ez, abs=1e-12)
    assert s.yaw == pytest.approx(math.remainder(yaw, math.tau))


@pytest.mark.parametrize("model", ["law", "model"])
@pytest.mark.parametrize(("bx", "by", "robot_yaw_deg"),
                         [(0.085, -0.02, 0.0), (0.085, 0.05, 0.0), (0.0, 0.085, 90.0)])
def test_obstacle_adds_field_pointing_toward_it(model, bx, by, robot_yaw_deg):
    """A box near the robot adds ΔB whose horizontal direction is the box's nearest point."""
    cfg = cfg_with(sim={"field_model": model})
    box = Box(bx, by, 0.08, 0.0)
    bare = SimWorld(cfg, [], 1)
    near = SimWorld(cfg, [box], 1)
    yaw = math.radians(robot_yaw_deg)
    r0 = bare.add_robot("r1", 0.0, 0.0, yaw)
    r1 = near.add_robot("r1", 0.0, 0.0, yaw)
    db = np.subtract(near.mag_field(r1), bare.mag_field(r0))
    qx, qy, _ = nearest_point(box, 0.0, 0.0)
    expect = math.atan2(qy, qx) - yaw
    assert np.hypot(db[0], db[1]) > 10 * UT
    assert math.remainder(math.atan2(db[1], db[0]) - expect, math.tau) == pytest.approx(
        0.0, abs=math.radians(1.0))


def test_own_assembly_residual_zero_when_ideal_nonzero_when_misaligned():
    """The robot's own magnets cancel at the midpoint, not with a tilt and sensor offset."""
    assert np.linalg.norm(make_field_model(cfg_with()).self_residual()) < 1e-9
    bent = cfg_with(magnets={"misalignment_deg": 3.0, "sensor_offset_m": (0.0, 0.0, 0.001)})
    for model in ("law", "model"):
        fm = make_field_model(with_overrides(bent, {"sim": {"field_model": model}}))
        assert np.linalg.norm(fm.self_residual()) > 10 * UT


def test_other_robot_is_a_field_source():
    """A second robot 10 cm away changes the first one's reading by tens of µT."""
    cfg = cfg_with()
    alone = SimWorld(cfg, [], 1)
    pair = SimWorld(cfg, [], 1)
    a0 = alone.add_robot("a", 0.0, 0.0, 0.0)
    a1 = pair.add_robot("a", 0.0, 0.0, 0.0)
    pair.add_robot("b", 0.1, 0.0, 0.0, parked=True)
    db = np.subtract(pair.mag_field(a1), alone.mag_field(a0))
    assert np.linalg.norm(db) > 10 * UT


def test_mag_noise_has_configured_sigma():
    """Noise per axis has the configured 1σ (3 µT) around the true field."""
    w = SimWorld(with_overrides(VirgoConfig(), {"sim": {"mag_noise_ut": 3.0}}), [], 7)
    r = w.add_robot("r1", 0.0, 0.0, 0.0)
    true = np.array(w.mag_field(r))
    samples = np.array([[s.bx, s.by, s.bz] for s in (w.sample_mag(r) for _ in range(4000))])
    sigma = (samples - true).std(axis=0) / UT
    assert np.allclose(sigma, 3.0, rtol=0.06)


def test_tabulated_model_matches_exact_model():
    """The lazily filled tables stay within 1 % of the charge model on random geometry."""
    cfg = cfg_with(sim={"field_model": "model_exact"})
    exact = make_field_model(cfg)
    tab = TabulatedFieldModel(exact, ("test-table",))
    rng = np.random.default_rng(3)
    checked = 0
    while checked < 40:
        cx, cy, yaw = rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(-3, 3)
        if nearest_point(Box(cx, cy, 0.08, yaw), 0.0, 0.0)[2] < 0.03:
            continue
        e, t = np.array(exact.box((cx, cy), 0.08, yaw)), np.array(tab.box((cx, cy), 0.08, yaw))
        assert np.linalg.norm(e - t) <= 0.01 * np.linalg.norm(e) + 1e-9
        d, alpha = rng.uniform(0.03, 0.3), rng.uniform(-3, 3)
        e, t = np.array(exact.wall(d, alpha)), np.array(tab.wall(d, alpha))
        assert np.linalg.norm(e - t) <= 0.01 * np.linalg.norm(e)
        checked += 1


def test_law_model_follows_eq6():
    """The fallback law gives |ΔB| = 5200 µT·cm³ / D³ for a box face D from the sensor."""
    fm = LawFieldModel(cfg_with())
    for d_cm in (3.0, 4.0, 6.0):
        db = fm.box((d_cm / 100 + 0.04, 0.0), 0.08, 0.0)
        assert np.linalg.norm(db) / UT == pytest.approx(5200 / d_cm**3)


# -- determinism --------------------------------------------------------------------------


def run_trace(seed: int) -> list[tuple]:
    cfg = with_overrides(VirgoConfig(), {})
    w = SimWorld(cfg, [Box(0.2, -0.02, 0.08, 0.0)], seed)
    w.add_robot("r1", 0.0, 0.0, 0.0)
    out: list[tuple] = []
    w.subscribe("r1", on_mag=lambda _r, s: out.append(("m", s.t, s.bx, s.by, s.yaw)),
                on_pose=lambda _r, p: out.append(("p", p.t, p.x, p.y)))
    drive(w, "r1", 0.03, 0.035, 3.0)
    return out


def test_same_seed_same_samples_other_seed_differs():
    """A run is reproducible bit for bit from its seed; another seed changes the noise."""
    a, b, c = run_trace(11), run_trace(11), run_trace(12)
    assert a == b
    assert len(a) == len(c) and a != c


def test_the_real_time_plants_keep_no_trace() -> None:
    """`virgort sim` and the mock firmware run for days: their worlds keep no trace (it
    grew by ~290 KiB a minute in the soak, bench/soak.py); a scenario's world keeps one."""
    from hil.robot_model import make_robot
    from virgort.cli.sim import build_world

    _, world = build_world(VirgoConfig(), ["r1"], None)
    _, scen_world = build_world(VirgoConfig(), ["r1"], "config/scenarios/paper_right.toml")
    for w in (world, scen_world):
        w.start(0.0)
        w.command("r1", 0.03, 0.03, now=0.0)
        w.advance_to(5.0)
        assert w.robots["r1"].trace == []
    for scenario in (None, "config/scenarios/paper_right.toml"):
        _, model = make_robot(VirgoConfig(), scenario)
        assert model.world.keep_trace is False
    kept = SimWorld(VirgoConfig())
    kept.add_robot("r1", 0.0, 0.0, 0.0)
    kept.start(0.0)
    kept.advance_to(1.0)
    assert len(kept.robots["r1"].trace) >= 19
