"""Tests of the obstacle detector (virgort/detector.py) on synthetic magnetometer streams.

The synthetic world: m = o + R(−ψ)·E + ΔB + noise, with a wall-like obstacle whose
distortion is ΔB = k/D³ (k = 5200 µT·cm³, paper eq. 6) along the wall normal, pointing
from the sensor toward the wall. `python -m tests.test_detector` prints the figures
quoted in docs/detector.md.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from virgort.config import DetectorConfig
from virgort.detector import Detector, earth_uncertainty, split_earth
from virgort.messages import MagSample

UT = 1e-6
HZ = 80.0
K_UT_CM3 = 5200.0
TURN_RATE = 1.3  # rad/s, the on-the-spot turn of the avoidance protocol


# ---------------------------------------------------------------------------
# Synthetic world


@dataclass
class World:
    """Background field of one robot: body-fixed offset o and world-fixed Earth E, T."""

    offset: np.ndarray  # (3,) body frame
    earth: np.ndarray  # (3,) world frame

    @classmethod
    def random(cls, rng: np.random.Generator, offset_ut: float = 300.0) -> World:
        heading = rng.uniform(-math.pi, math.pi)
        horiz = rng.uniform(30.0, 50.0)
        earth = np.array([horiz * math.cos(heading), horiz * math.sin(heading), -40.0])
        offset = rng.uniform(-offset_ut, offset_ut, size=3)
        return cls(offset * UT, earth * UT)

    def field(self, yaw: np.ndarray, extra: np.ndarray | None = None) -> np.ndarray:
        """Body-frame reading without noise for each yaw, (N, 3), T."""
        c, s = np.cos(yaw), np.sin(yaw)
        ex, ey, ez = self.earth
        b = np.empty((len(yaw), 3))
        b[:, 0] = self.offset[0] + c * ex + s * ey
        b[:, 1] = self.offset[1] - s * ex + c * ey
        b[:, 2] = self.offset[2] + ez
        if extra is not None:
            b += extra
        return b


def wall_field(distance_m: np.ndarray, bearing: float) -> np.ndarray:
    """Synthetic obstacle distortion in the body frame, (N, 3), T: k/D³ toward the wall."""
    mag = K_UT_CM3 / (distance_m / 0.01) ** 3 * UT
    out = np.zeros((len(distance_m), 3))
    out[:, 0] = mag * math.cos(bearing)
    out[:, 1] = mag * math.sin(bearing)
    return out


def samples(field: np.ndarray, yaw: np.ndarray, noise_ut: float, rng: np.random.Generator):
    noisy = field + rng.normal(0.0, noise_ut * UT, size=field.shape)
    return [
        MagSample(i / HZ, i, float(b[0]), float(b[1]), float(b[2]), float(y))
        for i, (b, y) in enumerate(zip(noisy, yaw, strict=True))
    ]


def patrol_yaw(rng: np.random.Generator, n: int) -> np.ndarray:
    """Yaw of a robot that drives straight 1.5–6 s, then turns ±90° (sometimes 180°)
    on the spot at 1.3 rad/s, for n samples."""
    yaw = np.empty(n)
    psi = rng.uniform(-math.pi, math.pi)
    i = 0
    while i < n:
        straight = int(rng.uniform(1.5, 6.0) * HZ)
        yaw[i : i + straight] = psi
        i += straight
        turn = rng.choice([-1.0, 1.0]) * (math.pi if rng.random() < 0.15 else math.pi / 2)
        steps = int(abs(turn) / TURN_RATE * HZ)
        ramp = psi + turn * np.arange(1, steps + 1) / steps
        yaw[i : i + steps] = ramp[: max(0, min(steps, n - i))]
        i += steps
        psi += turn
    return yaw


def approach(
    detector: Detector,
    world: World,
    rng: np.random.Generator,
    *,
    bearing: float,
    speed: float,
    noise_ut: float,
    start_m: float = 0.15,
    contact_m: float = 0.03,
    lead_s: float = 2.0,
):
    """Warm up standing still, then drive straight at a wall whose normal is at `bearing`
    in the body frame until the sensor is `contact_m` from it. Returns the distance when
    the flag first rose (None if it never did) and the α reported then."""
    yaw0 = rng.uniform(-math.pi, math.pi)
    closing = speed * math.cos(bearing)
    drive = int((start_m - contact_m) / closing * HZ) + 1
    lead = int(lead_s * HZ)
    dist = np.concatenate(
        [np.full(lead, start_m), np.maximum(start_m - closing * np.arange(drive) / HZ, contact_m)]
    )
    yaw = np.full(len(dist), yaw0)
    stream = samples(world.field(yaw, wall_field(dist, bearing)), yaw, noise_ut, rng)
    for d, smp in zip(dist, stream, strict=True):
        out = detector.update(smp)
        if out.flagged:
            return float(d), out.alpha, out
    return None, None, None


def run_patrol(detector: Detector, seed: int, minutes: float, noise_ut: float) -> int:
    """Flags raised by an obstacle-free patrol with turns."""
    rng = np.random.default_rng(seed)
    world = World.random(rng)
    n = int(minutes * 60 * HZ)
    yaw = patrol_yaw(rng, n)
    raised = 0
    was = False
    for smp in samples(world.field(yaw), yaw, noise_ut, rng):
        f = detector.update(smp).flagged
        raised += f and not was
        was = f
    return raised


def default_detector(**over) -> Detector:
    return Detector(DetectorConfig(**over))


# ---------------------------------------------------------------------------
# Pure laws: tables


def test_split_earth_recovers_both_parts():
    """With yaw spread the least-squares split returns the world-fixed field exactly."""
    o, e = complex(120e-6, -80e-6), complex(20e-6, 35e-6)
    w, s, m, p = 0.0, 0j, 0j, 0j
    for psi in np.linspace(0, 2.0, 50):
        u = complex(math.cos(psi), -math.sin(psi))
        meas = o + u * e
        w, s, m, p = w + 1, s + u, m + meas, p + u.conjugate() * meas
    got = split_earth(w, s, m, p, prior=0j, weight=1e-9)
    assert abs(got - e) < 1e-12


def test_split_earth_without_spread_keeps_prior():
    """Without yaw spread the data cannot separate the parts, so the prior stands."""
    u = complex(math.cos(0.3), -math.sin(0.3))
    meas = complex(1e-4, 2e-4)
    w, s, m, p = 10.0, 10 * u, 10 * meas, 10 * u.conjugate() * meas
    prior = complex(3e-5, -1e-5)
    assert abs(split_earth(w, s, m, p, prior=prior, weight=5.0) - prior) < 1e-15


@pytest.mark.parametrize(
    ("spread", "bound_ut", "weight", "noise_ut", "expect_ut"),
    [(0.0, 60.0, 40.0, 10.0, 60.0 + 30.0 / math.sqrt(40.0)),
     (360.0, 60.0, 40.0, 10.0, 6.0 + 30.0 / 20.0),
     (3960.0, 0.0, 40.0, 0.0, 0.0)],
)
def test_earth_uncertainty_table(spread, bound_ut, weight, noise_ut, expect_ut):
    """The split's error bound is the prior's share of its bound plus 3 noise σ/√spread."""
    # Two clusters of equal size at yaws 90° apart have spread = w/2.
    w = 2.0 * spread
    u = 0.5 * w * (1 + 0j) + 0.5 * w * (0 - 1j)
    got = earth_uncertainty(w, u, bound_ut * UT, weight, noise_ut * UT)
    assert got == pytest.approx(expect_ut * UT)


def test_config_rejects_admit_above_threshold():
    """A reference admission level at or above the threshold is a config error."""
    with pytest.raises(ValueError):  # noqa: PT011 - any refusal; its wording is not the claim
        DetectorConfig(admit_ut=30.0)


# ---------------------------------------------------------------------------
# Behaviour


def test_no_flag_before_warm_up():
    """A huge field from the first sample raises nothing until the window is full."""
    det = default_detector()
    for i in range(det.cfg.window_samples - 1):
        out = det.update(MagSample(i / HZ, i, 1e-3 * (i % 2), 0.0, 0.0, 0.0))
        assert not out.flagged
    assert not det.warmed_up
    det.update(MagSample(1.0, 999, 0.0, 0.0, 0.0, 0.0))
    assert det.warmed_up


def test_patrol_ten_minutes_no_false_alarm():
    """10 simulated minutes of driving with 90°/180° turns at 10 µT noise raise no flag."""
    assert run_patrol(default_detector(), seed=11, minutes=10.0, noise_ut=10.0) == 0


def test_turns_flag_without_yaw_compensation():
    """Control: the same patrol without yaw compensation does raise flags (the test bites)."""
    assert run_patrol(default_detector(compensate_yaw=False), seed=11, minutes=2.0,
                      noise_ut=3.0) > 0


def test_earth_field_is_learnt_from_turns():
    """After a patrol with turns the world-frame Earth estimate is within 2 µT of truth."""
    rng = np.random.default_rng(5)
    world = World.random(rng)
    det = default_detector()
    yaw = patrol_yaw(rng, int(60 * HZ))
    for smp in samples(world.field(yaw), yaw, 10.0, rng):
        det.update(smp)
    ex, ey = det.earth_estimate
    assert math.hypot(ex - world.earth[0], ey - world.earth[1]) < 2 * UT


@pytest.mark.parametrize("noise_ut", [3.0, 10.0])
def test_every_frontal_approach_flags_before_contact(noise_ut):
    """Approaches at −45…45° and 2–6 cm/s all flag before contact, α within noise."""
    rng = np.random.default_rng(int(noise_ut))
    for bearing_deg in (-45, -20, 0, 20, 45):
        for speed in (0.02, 0.04, 0.06):
            world = World.random(rng)
            det = default_detector()
            d, alpha, _ = approach(det, world, rng, bearing=math.radians(bearing_deg),
                                   speed=speed, noise_ut=noise_ut)
            assert d is not None and d > 0.03, (bearing_deg, speed)
            # Bound: at the threshold (25 µT) the α average over N samples has σ ≈
            # noise/√N per axis, so the bearing's 1σ is about noise/(25·√N) rad;
            # allow 4σ + 3°.
            sigma = noise_ut / (25.0 * math.sqrt(det.cfg.alpha_samples))
            tol = 3.0 + 4 * math.degrees(sigma)
            assert abs(math.degrees(alpha) - bearing_deg) < tol


def test_detection_reports_distance_when_flagged():
    """A flagged verdict carries a distance from the k·D^-n law, within 1 cm of the true
    distance (the synthetic wall is exactly k/D³). The error is the lagged reference's:
    it has itself moved toward the obstacle, so |ΔB| under-reads and D over-reads, more
    so when approaching slowly (measured over seeds 1–12, 2–6 cm/s, 3 and 10 µT: −0.4 to
    +0.95 cm; this case +0.57 cm)."""
    rng = np.random.default_rng(3)
    true_d, _, out = approach(default_detector(), World.random(rng), rng, bearing=0.0,
                              speed=0.03, noise_ut=3.0)
    assert out is not None and out.distance is not None and true_d is not None
    assert abs(out.distance - true_d) < 0.01, (out.distance, true_d)


def rear_ramp(bearing: float, v: float | None, seed: int = 4, noise_ut: float = 3.0):
    """Warm up 2 s at 15 cm, then close in on a wall whose normal is at `bearing` (body
    frame) at 3 cm/s down to 3.5 cm, feeding the robot's forward speed `v`. Returns
    (nearest distance fed, first flagged verdict or None)."""
    rng = np.random.default_rng(seed)
    world = World.random(rng)
    det = default_detector()
    dist = np.concatenate([np.full(160, 0.15),
                           np.maximum(0.15 - 0.03 * np.arange(int(5 * HZ)) / HZ, 0.035)])
    yaw = np.full(len(dist), rng.uniform(-math.pi, math.pi))
    stream = samples(world.field(yaw, wall_field(dist, bearing)), yaw, noise_ut, rng)
    for smp in stream:
        out = det.update(smp, v)
        if out.flagged:
            return float(dist.min()), out
    return float(dist.min()), None


@pytest.mark.parametrize("bearing_deg", [100.0, 120.0, 150.0, 180.0, -150.0])
@pytest.mark.parametrize("v", [None, 0.0, -0.03])
def test_obstacle_behind_does_not_flag(bearing_deg, v):
    """Steel closing in from behind or abeam (outside the ±90° frontal sector) down to
    3.5 cm raises no flag: a robot that stands (v = 0 or unknown) or backs up (v < 0)
    cannot tell it from steel, and the mirror would turn it toward the steel."""
    nearest, out = rear_ramp(math.radians(bearing_deg), v)
    assert nearest <= 0.04  # the approach really happens
    assert out is None, (out.alpha if out else None)


@pytest.mark.parametrize("bearing_deg", [150.0, 180.0, -150.0])
def test_growing_rear_field_while_driving_is_a_robot_ahead(bearing_deg):
    """The same field growing while the robot drives forward cannot be static steel
    (steel beyond 90° recedes from a robot driving forward): it is read as another
    robot ahead, flagged with α mirrored into the front."""
    _, out = rear_ramp(math.radians(bearing_deg), 0.03)
    assert out is not None
    mirrored = math.degrees(math.remainder(math.radians(bearing_deg) + math.pi, math.tau))
    assert abs(math.degrees(out.alpha) - mirrored) < 10.0


def test_no_mirror_toward_a_side_where_steel_was_just_seen():
    """Steel seen on the left front (≥ release level) and then a growing field from the
    left rear while driving: the mirror would put a robot on the right and turn the
    robot left, toward the steel; it is not mirrored, so nothing flags."""
    rng = np.random.default_rng(8)
    world = World.random(rng)
    det = default_detector()
    # 2 s clear, 1 s of steel at +60° and 6.5 cm (≈ 19 µT: above release, under the
    # threshold), then at once a field from +150° growing from 9 cm to 4 cm (it crosses
    # the threshold within the 3 s memory).
    d_side = np.concatenate([np.full(160, 1.0), np.full(80, 0.065), np.full(400, 1.0)])
    d_rear = np.concatenate([np.full(240, 1.0),
                             np.maximum(0.09 - 0.03 * np.arange(400) / HZ, 0.04)])
    yaw = np.full(len(d_side), 0.3)
    extra = wall_field(d_side, math.radians(60)) + wall_field(d_rear, math.radians(150))
    flags = [det.update(smp, 0.03).flagged
             for smp in samples(world.field(yaw, extra), yaw, 3.0, rng)]
    assert d_rear.min() <= 0.04
    assert not any(flags)
    # Control: without the steel on the left, the same rear field is mirrored and flags.
    det2 = default_detector()
    extra2 = wall_field(d_rear, math.radians(150))
    rng2 = np.random.default_rng(8)
    World.random(rng2)
    assert any(det2.update(smp, 0.03).flagged
               for smp in samples(world.field(yaw, extra2), yaw, 3.0, rng2))


def segment_field(pos: np.ndarray, yaw: np.ndarray, a: np.ndarray, b: np.ndarray):
    """Synthetic distortion of a finite face from a to b (world, m): k/D³ toward the
    face's nearest point, in the body frame, (N, 3), T."""
    ab = b - a
    t = np.clip(((pos - a) @ ab) / (ab @ ab), 0.0, 1.0)
    rel = a + t[:, None] * ab - pos
    d = np.linalg.norm(rel, axis=1)
    mag = K_UT_CM3 / (d / 0.01) ** 3 * UT
    world_dir = rel / d[:, None]
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.zeros((len(d), 3))
    out[:, 0] = mag * (c * world_dir[:, 0] + s * world_dir[:, 1])
    out[:, 1] = mag * (-s * world_dir[:, 0] + c * world_dir[:, 1])
    return out, d


def leave_obstacle(det: Detector, world: World, rng, noise_ut: float, bearing: float):
    """Stand 2 s, drive at 4 cm/s toward a 20 cm face whose normal is at `bearing`, stop
    4 cm from it, turn 90° away on the spot, drive 30 cm off. Returns the verdicts after
    the flag first cleared."""
    yaw0 = 0.3
    normal = np.array([math.cos(yaw0 + bearing), math.sin(yaw0 + bearing)])
    centre = 0.15 * normal
    tangent = np.array([-normal[1], normal[0]])
    a, b = centre - 0.10 * tangent, centre + 0.10 * tangent
    speed, step = 0.04, 0.04 / HZ
    heading = np.array([math.cos(yaw0), math.sin(yaw0)])
    pos, yaw = [np.zeros(2)] * int(2 * HZ), [yaw0] * int(2 * HZ)
    while segment_field(pos[-1][None], np.array([yaw0]), a, b)[1][0] > 0.04:
        assert len(pos) < 100 * HZ, "the path misses the face"
        pos.append(pos[-1] + step * heading)
        yaw.append(yaw0)
    sign = -1.0 if bearing > 0 else 1.0  # turn away from the obstacle's side
    steps = int(math.pi / 2 / TURN_RATE * HZ)
    yaw += [yaw0 + sign * math.pi / 2 * i / steps for i in range(1, steps + 1)]
    pos += [pos[-1]] * steps
    heading = np.array([math.cos(yaw[-1]), math.sin(yaw[-1])])
    for _ in range(int(0.30 / speed * HZ)):
        pos.append(pos[-1] + step * heading)
        yaw.append(yaw[-1])
    pos_a, yaw_a = np.array(pos), np.array(yaw)
    extra, _ = segment_field(pos_a, yaw_a, a, b)
    cleared, seen_flag, after = False, False, []
    for smp in samples(world.field(yaw_a, extra), yaw_a, noise_ut, rng):
        out = det.update(smp)
        seen_flag |= out.flagged
        cleared |= seen_flag and not out.flagged
        if cleared:
            after.append(out)
    assert seen_flag
    return after


@pytest.mark.parametrize("bearing_deg", [-30.0, 0.0, 30.0])
def test_leaving_obstacle_makes_no_phantom(bearing_deg):
    """Turning away from an obstacle and driving off raises no second flag."""
    rng = np.random.default_rng(7)
    after = leave_obstacle(default_detector(), World.random(rng), rng, 10.0,
                           math.radians(bearing_deg))
    assert after and not any(o.flagged for o in after)


def test_correct_prior_compensates_the_first_turn():
    """With the Earth field given as a prior the very first turn leaves |ΔB| at noise."""
    rng = np.random.default_rng(9)
    world = World.random(rng)
    det = default_detector(earth_prior_ut=(world.earth[0] / UT, world.earth[1] / UT))
    yaw = np.concatenate([np.zeros(200), np.linspace(0, math.pi / 2, 97), np.full(100, 1.5708)])
    mags = [det.update(smp).magnitude for smp in samples(world.field(yaw), yaw, 3.0, rng)]
    assert max(mags[150:]) < 10 * UT


def test_unknown_split_first_turn_is_large_but_not_flagged():
    """Without a prior the first turn mispredicts by tens of µT, and still raises no flag
    (the threshold allows for the unknown split), while the same turn with the split
    known is quiet: the margin is what keeps the cold detector silent."""
    rng = np.random.default_rng(9)
    world = World(np.array([150e-6, -80e-6, 40e-6]), np.array([45e-6, 0.0, -40e-6]))
    det = default_detector()
    yaw = np.concatenate([np.zeros(200), np.linspace(0, math.pi / 2, 97), np.full(300, 1.5708)])
    outs = [det.update(smp) for smp in samples(world.field(yaw), yaw, 1.0, rng)]
    assert max(o.magnitude for o in outs) > 30 * UT
    assert not any(o.flagged for o in outs)


def box_approach(asm, offset, rng, *, bearing: float, speed: float, noise_ut: float):
    """Stand 2 s, then drive at `speed` toward an 8 cm steel cube (magnetics box model)
    whose face normal is at `bearing`, the heading line meeting the face 18 cm ahead,
    until contact (D < 3 cm). Returns (D, α reported, α true, distance reported) when
    the flag rises, or None."""
    from virgort.magnetics import obstacles

    world = World(offset, np.array([35e-6, 10e-6, -40e-6]))
    background = world.field(np.array([0.2]))[0]
    centre0 = np.array([0.18, 0.0]) + 0.04 * np.array([math.cos(bearing), math.sin(bearing)])
    det = default_detector()
    for i in range(int(20 * HZ)):
        centre = centre0 - np.array([max(0.0, (i - 2 * HZ) / HZ * speed), 0.0])
        dist, alpha_true, _ = obstacles.box_geometry(centre, 0.08, bearing)
        if dist < 0.03:
            return None
        m = background + obstacles.box_distortion(asm, centre, 0.08, bearing)
        m = m + rng.normal(0, noise_ut * UT, 3)
        out = det.update(MagSample(i / HZ, i, *map(float, m), 0.2))
        if out.flagged:
            return dist, out.alpha, alpha_true, out.distance
    return None


def real_assembly():
    from virgort.config import MagnetsConfig
    from virgort.magnetics import assembly

    asm = assembly.SensorAssembly.from_config(MagnetsConfig(misalignment_deg=2.0))
    return asm, np.asarray(asm.field_at_sensor(), dtype=float).reshape(3)


def test_box_model_approach_flags_with_the_real_assembly():
    """Driving at an 8 cm steel cube (magnetics box model, real assembly offset) flags
    before contact with α within 5° of the true bearing of the nearest point."""
    asm, offset = real_assembly()
    rng = np.random.default_rng(12)
    for bearing_deg in (-30.0, 0.0, 30.0):
        hit = box_approach(asm, offset, rng, bearing=math.radians(bearing_deg), speed=0.04,
                           noise_ut=3.0)
        assert hit is not None, bearing_deg
        assert hit[0] > 0.03
        assert abs(math.degrees(hit[1] - hit[2])) < 5.0


def test_nan_sample_is_ignored_and_counted():
    """Non-finite or absurd samples change no state, are counted, repeat the last verdict."""
    det = default_detector()
    for i in range(200):
        det.update(MagSample(i / HZ, i, 1e-4, 2e-5, -4e-5, 0.1))
    before = det.update(MagSample(2.5, 200, 1e-4, 2e-5, -4e-5, 0.1))
    out = det.update(MagSample(2.6, 201, math.nan, 0.0, 0.0, 0.1))
    out2 = det.update(MagSample(2.7, 202, 0.0, 0.0, 0.0, math.inf))
    det.update(MagSample(2.8, 203, 1.0, 0.0, 0.0, 0.1))  # 1 T: beyond max_field_ut
    assert det.stats.rejected == 3 and det.stats.samples == 201
    assert (out.flagged, out.alpha, out.magnitude) == (before.flagged, before.alpha,
                                                        before.magnitude)
    assert out2.seq == 202


def test_reset_forgets_everything():
    """After reset the detector is cold again and its counters are zero."""
    det = default_detector()
    for i in range(300):
        det.update(MagSample(i / HZ, i, 1e-4, 0.0, 0.0, 0.0))
    assert det.warmed_up
    det.reset()
    assert not det.warmed_up and det.stats.samples == 0 and not det.flagged


def test_retune_keeps_the_earth_split():
    """retune() takes new thresholds and re-warms, but keeps the learnt Earth field."""
    rng = np.random.default_rng(5)
    world = World.random(rng)
    det = default_detector()
    yaw = patrol_yaw(rng, int(30 * HZ))
    for smp in samples(world.field(yaw), yaw, 3.0, rng):
        det.update(smp)
    learnt = det.earth_estimate
    det.retune(DetectorConfig(threshold_ut=30.0))
    assert det.cfg.threshold_ut == 30.0 and not det.warmed_up
    assert det.earth_estimate == pytest.approx(learnt)
    assert math.hypot(learnt[0] - world.earth[0], learnt[1] - world.earth[1]) < 2 * UT


def test_lasting_step_rebases_instead_of_flagging_forever():
    """A permanent step of the background ends up re-based: the flag does not stay up."""
    det = default_detector(max_flag_samples=400)
    step = 0.0
    flags = []
    for i in range(3000):
        if i == 500:
            step = 80e-6
        out = det.update(MagSample(i / HZ, i, 1e-4 + step, 0.0, 0.0, 0.0))
        flags.append(out.flagged)
    assert any(flags[500:600]) and not any(flags[-500:])
    assert det.stats.rebases == 1


@pytest.mark.slow  # a wall-clock bound: kept out of the quick run (review M7)
def test_update_speed_sanity():
    """One update costs well under a millisecond (generous bound; see docs for figures)."""
    rng = np.random.default_rng(0)
    world = World.random(rng)
    yaw = patrol_yaw(rng, 4000)
    stream = samples(world.field(yaw), yaw, 10.0, rng)
    det = default_detector()
    t0 = time.perf_counter()
    for smp in stream:
        det.update(smp)
    assert (time.perf_counter() - t0) / len(stream) < 1e-3


# ---------------------------------------------------------------------------
# Properties

finite_t = st.floats(-1e-2, 1e-2, allow_nan=False)
yaws = st.floats(-50.0, 50.0, allow_nan=False)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    bx=finite_t, by=finite_t, bz=finite_t,
    yaw_seq=st.lists(yaws, min_size=10, max_size=400),
)
def test_constant_body_field_never_flags(bx, by, bz, yaw_seq):
    """A constant body-frame field (no Earth part) never flags, whatever the yaw does."""
    det = default_detector()
    for i, y in enumerate([0.0] * 120 + yaw_seq):
        assert not det.update(MagSample(i / HZ, i, bx, by, bz, y)).flagged


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    earth_deg=st.floats(-180, 180), horiz_ut=st.floats(20, 60),
    offset=st.tuples(*[st.floats(-500, 500)] * 3),
    yaw_seq=st.lists(st.floats(-math.pi, math.pi), min_size=2, max_size=12),
)
def test_turning_in_a_constant_world_never_flags(earth_deg, horiz_ut, offset, yaw_seq):
    """Noise-free: any offset, any Earth field, any sequence of on-the-spot turns at
    1.3 rad/s raises no flag."""
    world = World(np.array(offset) * UT, np.array(
        [horiz_ut * math.cos(math.radians(earth_deg)), horiz_ut * math.sin(math.radians(
            earth_deg)), -40.0]) * UT)
    yaw = [yaw_seq[0]] * 200
    for target in yaw_seq[1:]:
        steps = max(1, int(abs(target - yaw[-1]) / TURN_RATE * HZ))
        yaw += list(np.linspace(yaw[-1], target, steps + 1)[1:]) + [target] * 80
    det = default_detector()
    yaw_a = np.array(yaw)
    for i, (b, y) in enumerate(zip(world.field(yaw_a), yaw_a, strict=True)):
        assert not det.update(MagSample(i / HZ, i, *map(float, b), float(y))).flagged


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    bearing_deg=st.floats(-45, 45), speed=st.floats(0.02, 0.06),
    seed=st.integers(0, 2**31), noise_ut=st.floats(0, 10),
)
def test_any_frontal_approach_flags_inside_sector(bearing_deg, speed, seed, noise_ut):
    """Any approach inside ±45° at 2–6 cm/s flags before contact, with |α| ≤ sector."""
    rng = np.random.default_rng(seed)
    det = default_detector()
    d, alpha, _ = approach(det, World.random(rng), rng, bearing=math.radians(bearing_deg),
                           speed=speed, noise_ut=noise_ut, lead_s=1.6)
    assert d is not None and d > 0.03
    assert abs(alpha) <= math.radians(det.cfg.frontal_sector_deg)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(*[st.floats(allow_nan=True, allow_infinity=True)] * 4),
                min_size=1, max_size=300))
def test_no_exception_for_any_input(rows):
    """Any floats (huge, tiny, inf, NaN) give a Detection and never raise."""
    det = default_detector(window_samples=5, lag_samples=2)
    for i, (bx, by, bz, y) in enumerate(rows):
        out = det.update(MagSample(i / HZ, i, bx, by, bz, y))
        assert out.seq == i
        if out.flagged:
            assert abs(out.alpha) <= math.pi


# ---------------------------------------------------------------------------
# Figures for docs/detector.md: `python -m tests.test_detector`


def _figures() -> None:  # pragma: no cover - a report, not a test
    seeds = range(1, 6)
    for noise in (3.0, 10.0):
        fa = [run_patrol(default_detector(), s, 10.0, noise) for s in seeds]
        print(f"patrol 10 min, noise {noise} µT, seeds {list(seeds)}: false alarms {fa}")
    for noise in (3.0, 10.0):
        rng = np.random.default_rng(100 + int(noise))
        dists, errs, misses, total = [], [], 0, 0
        for bearing_deg in range(-45, 46, 5):
            for speed in (0.02, 0.03, 0.04, 0.05, 0.06):
                for _ in range(3):
                    total += 1
                    d, a, _ = approach(default_detector(), World.random(rng), rng,
                                       bearing=math.radians(bearing_deg), speed=speed,
                                       noise_ut=noise)
                    if d is None:
                        misses += 1
                        continue
                    dists.append(d * 100)
                    errs.append(abs(math.degrees(a) - bearing_deg))
        print(f"approach noise {noise} µT: {total} runs, misses {misses}; flag at D = "
              f"{np.mean(dists):.2f} cm mean, {min(dists):.2f} min, {max(dists):.2f} max; "
              f"α error mean {np.mean(errs):.2f}°, max {max(errs):.2f}°")
    asm, offset = real_assembly()
    for noise in (3.0, 10.0):
        rng = np.random.default_rng(12)
        hits = [box_approach(asm, offset, rng, bearing=math.radians(b), speed=v,
                             noise_ut=noise)
                for b in range(-45, 46, 15) for v in (0.02, 0.04, 0.06)]
        ok = [h for h in hits if h is not None]
        d = [h[0] * 100 for h in ok]
        e = [abs(math.degrees(h[1] - h[2])) for h in ok]
        de = [(h[3] - h[0]) * 100 for h in ok]
        print(f"box model noise {noise} µT: {len(hits)} runs, misses {len(hits) - len(ok)}; "
              f"flag at D = {np.mean(d):.2f} cm mean, {min(d):.2f} min, {max(d):.2f} max; "
              f"α error mean {np.mean(e):.2f}°, max {max(e):.2f}°; distance estimate − "
              f"truth {np.mean(de):.2f} cm mean")
    rng = np.random.default_rng(0)
    world = World.random(rng)
    yaw = patrol_yaw(rng, 48000)
    stream = samples(world.field(yaw), yaw, 10.0, rng)
    det = default_detector()
    t0 = time.perf_counter()
    for smp in stream:
        det.update(smp)
    print(f"update: {(time.perf_counter() - t0) / len(stream) * 1e6:.1f} µs per sample "
          f"over {len(stream)} samples")


if __name__ == "__main__":  # pragma: no cover
    _figures()


def test_another_robot_ahead_is_flagged_at_its_bearing() -> None:
    """Another robot's opposing magnets push field away from it; a reading from straight
    behind is read as that robot ahead, so the flag rises with α on the robot's side."""
    import numpy as np

    from virgort.config import DetectorConfig, VirgoConfig
    from virgort.detector import Detector
    from virgort.messages import MagSample
    from virgort.sim.world import MagneticsFieldModel

    field = MagneticsFieldModel(VirgoConfig())
    for side in (+1, -1):
        det = Detector(DetectorConfig())
        flagged = None
        for k in range(600):
            # The other robot closes in from 40 cm ahead at 20° to one side.
            r = 0.40 - k * 0.0005
            rel = (r * math.cos(math.radians(20 * side)), r * math.sin(math.radians(20 * side)))
            b = np.asarray(field.robot(rel, math.pi)) if k > 150 else np.zeros(3)
            # Our robot drives toward it (4 cm/s): the evidence for "a robot, not steel".
            d = det.update(MagSample(k / 80, k, 30e-6 + b[0], b[1], -40e-6 + b[2], 0.0),
                           0.04)
            if d.flagged:
                flagged = (r, d.alpha)
                break
        assert flagged is not None, "another robot was never flagged"
        r_at, alpha = flagged
        assert r_at > 0.09  # well before the shells (6 cm apart at contact) touch
        assert math.copysign(1, alpha) == side and abs(math.degrees(alpha) - 20 * side) < 15
