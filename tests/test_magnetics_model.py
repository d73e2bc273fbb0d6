"""Charge model, catalogue and assembly: literal tables, the magpylib cross-check."""

from __future__ import annotations

import math

import numpy as np
import pytest

from virgort.errors import ConfigError
from virgort.magnetics.assembly import SensorAssembly
from virgort.magnetics.catalog import CATALOG, get_magnet, load_catalog
from virgort.magnetics.charge_model import prism_field, rectangle_solid_angle, rot_z, tilt

TABLE1 = [("a", 0.5754), ("b", 0.1448), ("c", 0.6353), ("d", 0.2704)]


@pytest.mark.parametrize(("name", "field_T"), TABLE1)
def test_table1_surface_field(name: str, field_T: float) -> None:
    """Table 1's surface fields are reproduced within 0.1 % at Br = 1.32 T."""
    assert CATALOG[name].surface_field_T() == pytest.approx(field_T, rel=1e-3)


@pytest.mark.parametrize(("name", "field_T"), TABLE1)
def test_surface_field_matches_prism_model_just_above_face(name: str, field_T: float) -> None:
    """The closed-form surface field equals the prism model evaluated at the pole face."""
    m = CATALOG[name]
    p = np.array([0.0, 0.0, m.H_m / 2 * (1 + 1e-9)])
    b = prism_field(p, (0, 0, 0), m.dims_m, 1.32)
    assert b[2] == pytest.approx(m.surface_field_T(), rel=1e-6)


@pytest.mark.parametrize(
    ("name", "L_in", "H_in", "gamma"),
    [
        ("a", 0.25, 0.25, 1.0),
        ("b", 0.5, 1 / 16, 8.0),
        ("c", 0.25, 0.5, 0.5),
        ("d", 0.5, 0.125, 4.0),
    ],
)
def test_table1_geometry(name: str, L_in: float, H_in: float, gamma: float) -> None:
    """Catalogue sizes are the exact inch sizes; volume is L²H (not the paper's 4×)."""
    m = CATALOG[name]
    assert m.L_m == pytest.approx(L_in * 0.0254)
    assert m.H_m == pytest.approx(H_in * 0.0254)
    assert m.aspect_ratio == pytest.approx(gamma)
    assert m.to_json()["volume_cm3"] == pytest.approx((L_in * 2.54) ** 2 * H_in * 2.54, rel=1e-5)


def test_magpylib_cross_check() -> None:
    """prism_field agrees with magpylib's Cuboid to 1e-10 relative outside the magnet
    (README: "~1e-11"; measured 4.3e-12), for a rotated, off-centre prism with a
    magnetisation that has all three components. magpylib is a declared test
    dependency: its absence is a failure, not a skip."""
    import magpylib
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(7)
    dims = np.array([0.0127, 0.008, 0.003175])
    centre = np.array([0.001, -0.002, 0.02])
    rot = tilt(0.3, 1.0) @ rot_z(0.7)
    pol = np.array([0.2, -0.4, 1.32])
    pts = rng.uniform(-0.06, 0.06, (3000, 3)) + centre
    local = (pts - centre) @ rot
    pts = pts[~np.all(np.abs(local) < dims / 2 + 1e-4, axis=1)]
    cub = magpylib.magnet.Cuboid(
        polarization=pol, dimension=dims, position=centre, orientation=Rotation.from_matrix(rot)
    )
    ref = cub.getB(pts)
    ours = prism_field(pts, centre, dims, pol, rot)
    err = np.linalg.norm(ours - ref, axis=1) / np.linalg.norm(ref, axis=1)
    assert len(pts) > 2500
    assert err.max() < 1e-10, err.max()


@pytest.mark.parametrize(
    ("p", "half_u", "half_v", "omega"),
    [
        ((0.0, 0.0, 1e-9), 1.0, 1.0, 2 * math.pi),  # on the face: a hemisphere
        ((0.0, 0.0, 1.0), 1.0, 1.0, 4 * math.pi / 6),  # cube face from the centre
        ((0.0, 0.0, -1.0), 1.0, 1.0, 4 * math.pi / 6),  # either side
    ],
)
def test_rectangle_solid_angle_table(p, half_u, half_v, omega) -> None:
    """Solid angle of a square: 2π when touching, 4π/6 from a cube's centre."""
    assert float(rectangle_solid_angle(p, half_u, half_v)) == pytest.approx(omega, rel=1e-6)


def test_assembly_geometry_and_symmetry() -> None:
    """Magnet centres sit at ±(W+H)/2; the ideal assembly's own field vanishes at the
    midpoint and is purely radial on the midplane, pointing outward (N faces inward)."""
    m = CATALOG["d"]
    asm = SensorAssembly(m, 0.04)
    assert asm.centers[0, 2] == pytest.approx((0.04 + m.H_m) / 2)
    assert asm.centers[1, 2] == pytest.approx(-(0.04 + m.H_m) / 2)
    assert np.abs(asm.field_at_sensor()).max() < 1e-12
    b = asm.field(np.array([0.05, 0.0, 0.0]))
    assert b[0] > 0 and abs(b[1]) < 1e-15 and abs(b[2]) < 1e-15


def test_imperfections_make_a_bias() -> None:
    """A tilted top magnet or an offset sensor leaves a nonzero own field at the sensor."""
    m = CATALOG["d"]
    tilted = SensorAssembly(m, 0.04, misalignment_rad=math.radians(2))
    offset = SensorAssembly(m, 0.04, sensor_offset_m=(0.0, 0.0, 0.001))
    assert np.linalg.norm(tilted.field_at_sensor()) > 1e-6
    assert np.linalg.norm(offset.field_at_sensor()) > 1e-6


def test_unknown_magnet_names_known_ones() -> None:
    """get_magnet on a missing name raises ConfigError listing the catalogue."""
    with pytest.raises(ConfigError, match="known: a, b"):
        get_magnet("nope")


def test_user_catalog_adds_and_validates(tmp_path) -> None:
    """A TOML catalogue adds magnets; a bad entry's error names the field."""
    good = tmp_path / "good.toml"
    good.write_text('[[magnet]]\nname = "x"\nL_cm = 1.0\nH_cm = 0.2\n')
    cat = load_catalog(good)
    assert cat["x"].L_m == pytest.approx(0.01) and "d" in cat
    bad = tmp_path / "bad.toml"
    bad.write_text('[[magnet]]\nname = "x"\nL_cm = -1.0\nH_cm = 0.2\n')
    with pytest.raises(ConfigError) as info:
        load_catalog(bad)
    assert info.value.field == "magnet.0.L_cm"
