"""What an obstacle adds to the field at the magnetometer: the paper's infinite wall
(image method, eq. 1 and A1–A5), a finite steel box, and another robot's magnets.

Called by the simulated plant every magnetometer sample, so one evaluation is a single
vectorised pass over the two image magnets (tens of µs); results are body-frame T.
"""

from __future__ import annotations

import math

import numpy as np

from virgort.errors import VirgortError
from virgort.magnetics.assembly import SensorAssembly
from virgort.magnetics.charge_model import FloatArray, prism_field_local

# Proper rotation that undoes the handedness flip of a mirror; a prism with a square
# cross-section is unchanged by negating one transverse axis.
_FLIP_Y = np.diag([1.0, -1.0, 1.0])

# Finite steel box: the infinite-wall image of the plane tangent to the box at its nearest
# point, scaled by  min(1, BOX_GAIN · (D / 1 cm)^BOX_EXPONENT · Ω / Ω_ref(D)).
# Ω is the solid angle the box subtends at the sensor and Ω_ref(D) that of the reference
# 8 cm cube met face-on at the same D, so other sizes and oblique faces scale with their
# angular extent; the cap keeps a box weaker than the infinite wall. BOX_GAIN and
# BOX_EXPONENT come from `calibrate.fit_box_model()`: with magnet d at the shipped
# W = 4 cm, the face-on 8 cm cube then follows the paper's eq. (6), |ΔB| = 5200 µT·cm³/D³,
# over D = 3.5…8 cm (refit gives k = 5200, n = 3; pointwise within 2.5 %). The wall alone
# falls about as D^-4 there and is ~2× too strong at 3.5 cm; the scale stands for what
# the wall ignores (finite permeability, height and width of real steel).
BOX_GAIN = 0.185159
BOX_EXPONENT = 0.801575
BOX_REF_SIZE_M = 0.08


class GeometryError(VirgortError, ValueError):
    """An obstacle placement that the model cannot evaluate (e.g. the sensor inside it)."""


def _field_of_prisms(
    centers: FloatArray, rotations: FloatArray, half: FloatArray, pol: FloatArray,
    point: FloatArray,
) -> FloatArray:
    """Sum over prisms (index m) of their field at one point, T."""
    d = point - centers  # (m, 3)
    local = np.matmul(d[:, None, :], rotations)[:, 0, :]  # rows: Rᵀ d
    b_local = prism_field_local(local, half, pol)
    b: FloatArray = np.matmul(rotations, b_local[:, :, None])[:, :, 0].sum(axis=0)
    return b


def wall_images(
    assembly: SensorAssembly, distance_m: float, alpha_rad: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Image magnets (centres, axes, polarisations) of the assembly in a wall.

    The wall is the vertical plane n·p = distance_m with n = (cos α, sin α, 0). Infinite
    permeability means tangential H = 0 on the wall: images are mirrored, charge negated.
    (`wall_distortion` uses the equivalent shortcut below; this form is for plots/tests.)
    """
    n = np.array([math.cos(alpha_rad), math.sin(alpha_rad), 0.0])
    c = assembly.centers
    centers = c - 2.0 * (c @ n - distance_m)[:, None] * n
    mirror = np.eye(3) - 2.0 * np.outer(n, n)
    rotations = mirror @ assembly.rotations @ _FLIP_Y
    return centers, rotations, -assembly.polarization


def wall_distortion(assembly: SensorAssembly, distance_m: float, alpha_rad: float) -> FloatArray:
    """ΔB (3,) T at the magnetometer from an infinitely permeable, infinitely tall wall.

    distance_m: perpendicular distance from the body origin (the nominal sensor
    position) to the wall plane — along the heading it is distance_m / cos α; alpha_rad:
    bearing of the foot of that perpendicular (the wall normal), CCW from forward.
    ΔB is the image field alone; with both N faces inward it points toward the wall.
    """
    if not distance_m > 0:
        raise GeometryError(f"wall distance must be positive, got {distance_m!r} m")
    n = np.array([math.cos(alpha_rad), math.sin(alpha_rad), 0.0])
    s = assembly.sensor
    # The mirror M is an isometry and an involution, so the image field at s equals the
    # real assembly's field at M(s), reflected and negated (the image charge is opposite).
    mirrored = s - 2.0 * (float(s @ n) - distance_m) * n
    b = assembly.field(mirrored)
    return -(b - 2.0 * float(b @ n) * n)


def box_geometry(
    center_xy: tuple[float, float] | FloatArray, size_m: float, yaw_rad: float = 0.0
) -> tuple[float, float, float]:
    """(D, α, Ω) of a cube seen from the body origin.

    The cube has side `size_m`, its centre at `center_xy` (body frame) and at the
    sensor's height, rotated `yaw_rad` about z. D is the Euclidean distance from the body
    origin to the nearest point of its surface (face-on this is the perpendicular
    distance, and also the distance along the approach direction); α the bearing of that
    point; Ω the solid angle (sr) the cube subtends.
    """
    h = 0.5 * size_m
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    cx_, cy_ = float(center_xy[0]), float(center_xy[1])
    # Body origin in the cube's frame.
    px = -(cy * cx_ + sy * cy_)
    py = -(-sy * cx_ + cy * cy_)
    qx = min(max(px, -h), h)
    qy = min(max(py, -h), h)
    dx, dy = qx - px, qy - py
    dist = math.hypot(dx, dy)
    if dist <= 0.0:
        raise GeometryError("the sensor is inside the box")
    alpha = math.atan2(sy * dx + cy * dy, cy * dx - sy * dy)
    omega = 0.0
    if abs(px) > h:
        omega += _square_solid_angle(py, abs(px) - h, h)
    if abs(py) > h:
        omega += _square_solid_angle(px, abs(py) - h, h)
    return dist, alpha, omega


def _square_solid_angle(offset: float, w: float, h: float) -> float:
    """Solid angle of the square |u|, |v| ≤ h at distance w, seen from (offset, 0).

    Scalar twin of `charge_model.rectangle_solid_angle` (numpy costs more than the math
    for one point; a test keeps the two equal).
    """
    total = 0.0
    for su in (1.0, -1.0):
        u = offset + su * h
        for sv in (1.0, -1.0):
            v = sv * h
            total += su * sv * math.atan(u * v / (w * math.sqrt(u * u + v * v + w * w)))
    return total


def box_distortion(
    assembly: SensorAssembly,
    center_xy: tuple[float, float] | FloatArray,
    size_m: float,
    yaw_rad: float = 0.0,
    *,
    gain: float | None = None,
    exponent: float | None = None,
) -> FloatArray:
    """ΔB (3,) T at the magnetometer from a steel cube (see `box_geometry` for D and α).

    Approximation (see BOX_GAIN): the wall image of the plane tangent to the cube at its
    nearest point, times `box_scale`. The direction is the wall's, so α is recovered as
    for a wall; `gain`/`exponent` override the fitted constants (for refitting).
    """
    dist, alpha, omega = box_geometry(center_xy, size_m, yaw_rad)
    return box_scale(dist, omega, gain=gain, exponent=exponent) * wall_distortion(
        assembly, dist, alpha
    )


def box_scale(
    distance_m: float, omega_sr: float, *, gain: float | None = None,
    exponent: float | None = None,
) -> float:
    """The factor on the wall image for a box at `distance_m` subtending `omega_sr`."""
    g = BOX_GAIN if gain is None else gain
    e = BOX_EXPONENT if exponent is None else exponent
    h = 0.5 * BOX_REF_SIZE_M
    ref = 4.0 * math.atan(h * h / (distance_m * math.sqrt(2.0 * h * h + distance_m**2)))
    scale: float = min(1.0, g * (distance_m / 0.01) ** e * omega_sr / ref)
    return scale


def source_field(
    assembly: SensorAssembly,
    rel_xy: tuple[float, float] | FloatArray,
    rel_yaw: float,
    at: FloatArray | None = None,
) -> FloatArray:
    """B (3,) T at our magnetometer from another robot's magnets, in our body frame.

    `assembly` describes the other robot's magnets; its body origin sits at `rel_xy`
    in our body frame with heading `rel_yaw` relative to ours (same height). `at` is our
    magnetometer position (default: the body origin). Neither robot's shell or chassis
    is modelled as ferromagnetic.
    """
    c, s = math.cos(rel_yaw), math.sin(rel_yaw)
    yaw = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    offset = np.array([float(rel_xy[0]), float(rel_xy[1]), 0.0])
    centers = assembly.centers @ yaw.T + offset
    rotations = yaw @ assembly.rotations
    point = np.zeros(3) if at is None else np.asarray(at, dtype=float)
    return _field_of_prisms(centers, rotations, assembly.half, assembly.polarization, point)
