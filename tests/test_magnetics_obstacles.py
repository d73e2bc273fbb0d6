"""Wall, box and other-robot fields, the inverse (eq. 2, eq. 6, Fig. 17), design trends."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from virgort.magnetics import calibrate, design, inverse, obstacles
from virgort.magnetics.assembly import SensorAssembly
from virgort.magnetics.catalog import CATALOG
from virgort.magnetics.charge_model import rectangle_solid_angle

D_ASM = SensorAssembly(CATALOG["d"], 0.04)
ABCD = [CATALOG[n] for n in "abcd"]


def _images_field(asm: SensorAssembly, dist: float, alpha: float) -> np.ndarray:
    """Direct sum over explicitly built image prisms (the slow, obvious way)."""
    from virgort.magnetics.charge_model import prism_field

    centres, rots, pols = obstacles.wall_images(asm, dist, alpha)
    dims = np.array(asm.magnet.dims_m)
    return sum(prism_field(asm.sensor, c, dims, p, r) for c, r, p in zip(centres, rots, pols,
                                                                        strict=True))


@pytest.mark.parametrize("alpha_deg", [-45.0, -20.0, 0.0, 20.0, 45.0])
def test_mirror_shortcut_equals_explicit_images(alpha_deg: float) -> None:
    """wall_distortion (mirror identity) equals the field of explicit image magnets, also
    for a tilted magnet and an offset sensor."""
    asm = SensorAssembly(
        CATALOG["d"], 0.04, misalignment_rad=0.05, sensor_offset_m=(1e-3, 5e-4, 3e-4)
    )
    a = math.radians(alpha_deg)
    np.testing.assert_allclose(
        obstacles.wall_distortion(asm, 0.05, a), _images_field(asm, 0.05, a), rtol=1e-9, atol=1e-15
    )


@settings(max_examples=60, deadline=None)
@given(alpha_deg=st.floats(-45, 45), dist_cm=st.floats(3.0, 12.0))
def test_wall_angle_recovered_noise_free(alpha_deg: float, dist_cm: float) -> None:
    """Noise-free, eq. (2) recovers the wall's approach angle within 0.05° over ±45°."""
    db = obstacles.wall_distortion(D_ASM, dist_cm / 100, math.radians(alpha_deg))
    assert math.degrees(inverse.approach_angle(db)) == pytest.approx(alpha_deg, abs=0.05)


def test_distortion_points_toward_obstacle() -> None:
    """With N faces inward ΔB points toward the wall (right-front wall → ΔBx > 0 > ΔBy);
    S faces inward would flip it, so the convention depends on the assembly."""
    db = obstacles.wall_distortion(D_ASM, 0.05, math.radians(-30))
    assert db[0] > 0 and db[1] < 0
    flipped = SensorAssembly(CATALOG["d"], 0.04, br_T=-1.32)  # S faces inward
    assert np.allclose(obstacles.wall_distortion(flipped, 0.05, -0.5),
                       -obstacles.wall_distortion(D_ASM, 0.05, -0.5))


@settings(max_examples=80, deadline=None)
@given(
    mag_ut=st.floats(1.0, 5000.0), k=st.floats(100.0, 20000.0), n=st.floats(1.5, 5.0)
)
def test_distance_law_inverse_roundtrip(mag_ut: float, k: float, n: float) -> None:
    """distance_from_magnitude inverts magnitude_from_distance for any k, n."""
    k_si = inverse.k_si(k, n)
    d = inverse.distance_from_magnitude(mag_ut * 1e-6, k_si, n)
    assert inverse.magnitude_from_distance(d, k_si, n) == pytest.approx(mag_ut * 1e-6, rel=1e-9)
    assert inverse.k_ut_cm(k_si, n) == pytest.approx(k, rel=1e-12)


@settings(max_examples=80, deadline=None)
@given(x_cm=st.floats(2.0, 15.0), y_cm=st.floats(-15.0, 15.0))
def test_locate_inverts_a_field_built_from_the_law(x_cm: float, y_cm: float) -> None:
    """locate() returns the point whose bearing and law-distance produced ΔB."""
    k, n = inverse.k_si(5200.0, 3.0), 3.0
    d = math.hypot(x_cm, y_cm) / 100
    a = math.atan2(y_cm, x_cm)
    m = inverse.magnitude_from_distance(d, k, n)
    x, y = inverse.locate(np.array([m * math.cos(a), m * math.sin(a), 0.0]), k, n)
    assert x == pytest.approx(x_cm / 100, abs=1e-9) and y == pytest.approx(y_cm / 100, abs=1e-9)


@pytest.mark.parametrize(
    ("d_m", "mag"), [([0.01, 0.02, 0.04], [8.0, 1.0, 0.125])]
)
def test_fit_power_law_table(d_m, mag) -> None:
    """fit_power_law recovers k and n of exact data (here 8e-6·D^-3 in SI)."""
    k, n = inverse.fit_power_law(d_m, mag)
    assert n == pytest.approx(3.0)
    assert k == pytest.approx(8e-6)


def test_box_constants_match_their_fit() -> None:
    """BOX_GAIN/BOX_EXPONENT equal calibrate.fit_box_model() (paper eq. 6 at W = 4 cm)."""
    g, e = calibrate.fit_box_model()
    assert math.isclose(obstacles.BOX_GAIN, g, rel_tol=1e-5)
    assert math.isclose(obstacles.BOX_EXPONENT, e, rel_tol=1e-5)


def test_face_on_box_follows_paper_law() -> None:
    """The face-on 8 cm cube, magnet d at W = 4 cm, refits to k ≈ 5200 µT·cm³, n ≈ 3."""
    d = np.arange(3.5, 8.01, 0.5) / 100
    mags = [np.linalg.norm(obstacles.box_distortion(D_ASM, (x + 0.04, 0.0), 0.08)) for x in d]
    k, n = inverse.fit_power_law(d, mags)
    assert n == pytest.approx(3.0, abs=0.01)
    assert inverse.k_ut_cm(k, n) == pytest.approx(5200, rel=0.01)


def test_box_is_weaker_than_wall_and_smaller_box_weaker() -> None:
    """A box never exceeds the infinite wall, and a smaller cube distorts less."""
    for d in (0.035, 0.05, 0.08, 0.12):
        wall = np.linalg.norm(obstacles.wall_distortion(D_ASM, d, 0.0))
        big = np.linalg.norm(obstacles.box_distortion(D_ASM, (d + 0.04, 0.0), 0.08))
        small = np.linalg.norm(obstacles.box_distortion(D_ASM, (d + 0.02, 0.0), 0.04))
        assert small < big <= wall


@pytest.mark.parametrize(
    ("centre", "size", "yaw", "dist", "alpha_deg"),
    [
        ((0.09, 0.0), 0.08, 0.0, 0.05, 0.0),
        ((0.0, -0.09), 0.08, 0.0, 0.05, -90.0),
        ((0.09, 0.09), 0.08, 0.0, math.hypot(0.05, 0.05), 45.0),  # nearest point a corner
    ],
)
def test_box_geometry_table(centre, size, yaw, dist, alpha_deg) -> None:
    """D is the distance to the nearest surface point and α its bearing."""
    d, a, omega = obstacles.box_geometry(centre, size, yaw)
    assert d == pytest.approx(dist) and math.degrees(a) == pytest.approx(alpha_deg)
    assert 0 < omega < 2 * math.pi


def test_box_solid_angle_scalar_twin() -> None:
    """The fast scalar solid angle equals charge_model.rectangle_solid_angle."""
    d, _, omega = obstacles.box_geometry((0.09, 0.0), 0.08, 0.0)
    assert omega == pytest.approx(float(rectangle_solid_angle((0.0, 0.0, d), 0.04, 0.04)))


def test_sensor_inside_box_is_an_error() -> None:
    """A box enclosing the sensor raises GeometryError (a VirgortError)."""
    with pytest.raises(obstacles.GeometryError):
        obstacles.box_distortion(D_ASM, (0.01, 0.0), 0.08)


def test_source_field_is_the_other_assembly() -> None:
    """Another robot's field equals its assembly field at our position, rotated."""
    rel, yaw = np.array([0.08, 0.03]), 0.7
    ours = obstacles.source_field(D_ASM, rel, yaw)
    c, s = math.cos(yaw), math.sin(yaw)
    r = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    their_frame_point = r.T @ (-np.array([rel[0], rel[1], 0.0]))
    np.testing.assert_allclose(ours, r @ D_ASM.field(their_frame_point), rtol=1e-12)
    assert np.linalg.norm(ours) > 1e-6


def test_sweep_matches_single_evaluations() -> None:
    """The vectorised design sweep equals wall_distortion point by point."""
    sweep = design.wall_sweep(ABCD, [0.02, 0.06], [0.03, 0.07], [-0.5, 0.2])
    for i, m in enumerate(ABCD):
        for j, w in enumerate([0.02, 0.06]):
            asm = SensorAssembly(m, w)
            for k, d in enumerate([0.03, 0.07]):
                for l, a in enumerate([-0.5, 0.2]):
                    ref = np.linalg.norm(obstacles.wall_distortion(asm, d, a))
                    assert sweep[i, j, k, l] == pytest.approx(ref, rel=1e-9)


def test_aspect_ratio_effect_fades_with_separation() -> None:
    """(a − b)/a of Σ|ΔB| is positive and falls 2 → 4 → 6 cm, in design.md's bands."""
    rel = []
    for w in (0.02, 0.04, 0.06):
        ev = {e.magnet: e for e in design.evaluate(ABCD, [w])}
        rel.append((ev["a"].sum_abs_db_ut - ev["b"].sum_abs_db_ut) / ev["a"].sum_abs_db_ut)
    assert rel[0] > rel[1] > rel[2] > 0
    assert 0.13 <= rel[0] <= 0.15 and 0.04 <= rel[1] <= 0.06 and rel[2] < 0.02


def test_objective_ranking_and_optimum() -> None:
    """At W = 6 cm objective (4) ranks c > d > a > b; c and d peak between 6.5 and 9 cm."""
    ev = {e.magnet: e.objective_ut_cm for e in design.evaluate(ABCD, [0.06])}
    assert ev["c"] > ev["d"] > ev["a"] > ev["b"]
    optima, best = design.optimize(ABCD[2:], max_separation_m=0.04)
    for o in optima:
        assert 0.065 <= o.best_separation_m <= 0.09
        assert o.constrained_separation_m == pytest.approx(0.04)
    assert best is not None and best.constrained_objective_ut_cm == max(
        o.constrained_objective_ut_cm for o in optima
    )


def test_calibration_study_within_table3() -> None:
    """The default (noisy, imperfect) calibration's max error is ≤ Table 3's 3.2°, and the
    ideal noise-free rig recovers the angles within 0.05° and the law k=5200, n=3."""
    r = calibrate.run_calibration()
    assert r.max_error_deg <= 3.2
    assert r.to_json()["angles"][0]["designed_deg"] == -45.0
    ideal = calibrate.run_calibration(
        calibrate.CalibrationSetup(noise_ut=0.0, misalignment_deg=0.0, sensor_offset_m=(0, 0, 0))
    )
    assert ideal.max_error_deg < 0.05
    assert ideal.n == pytest.approx(3.0, abs=0.01)
    assert ideal.k_ut_cm == pytest.approx(5200, rel=0.01)


def test_calibration_is_deterministic() -> None:
    """The same seed gives the same result; another seed a different one."""
    a = calibrate.run_calibration().to_json()
    assert a == calibrate.run_calibration().to_json()
    assert a != calibrate.run_calibration(calibrate.CalibrationSetup(seed=2)).to_json()
