"""The sensor assembly: two identical square magnets, N faces inward, the magnetometer
midway between them; with the imperfections the calibration study needs.

Obstacles (`obstacles.py`) and the design sweep read its precomputed geometry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from virgort.config import MagnetsConfig
from virgort.magnetics.catalog import DEFAULT_BR_T, MagnetSpec, get_magnet
from virgort.magnetics.charge_model import FloatArray, prism_field_local, tilt


@dataclass(frozen=True)
class SensorAssembly:
    """Two magnets at z = ±(W + H)/2 in the body frame (x forward, y left, z up).

    separation_m is W, the gap between the two inner pole faces. The top magnet is
    polarised −z and the bottom one +z, so both inner faces are north poles.
    misalignment_rad tilts the top magnet's axis toward `misalignment_azimuth_rad`
    (about its own centre); sensor_offset_m is the magnetometer's true position
    relative to the nominal midpoint, which stays the body-frame origin.
    """

    magnet: MagnetSpec
    separation_m: float
    br_T: float = DEFAULT_BR_T
    misalignment_rad: float = 0.0
    misalignment_azimuth_rad: float = 0.0
    sensor_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    # Precomputed per magnet (index 0 top, 1 bottom): centre, axes (columns), half sides,
    # signed polarisation along the magnet's own z.
    centers: FloatArray = field(init=False, repr=False, compare=False)
    rotations: FloatArray = field(init=False, repr=False, compare=False)
    half: FloatArray = field(init=False, repr=False, compare=False)
    polarization: FloatArray = field(init=False, repr=False, compare=False)
    sensor: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not self.separation_m > 0:
            raise ValueError("separation_m must be positive")
        z0 = 0.5 * (self.separation_m + self.magnet.H_m)
        centers = np.array([[0.0, 0.0, z0], [0.0, 0.0, -z0]])
        rotations = np.stack(
            [tilt(self.misalignment_rad, self.misalignment_azimuth_rad), np.eye(3)]
        )
        half = np.tile(0.5 * np.array(self.magnet.dims_m), (2, 1))
        pol = np.array([-self.br_T, self.br_T])
        for name, value in (
            ("centers", centers),
            ("rotations", rotations),
            ("half", half),
            ("polarization", pol),
            ("sensor", np.array(self.sensor_offset_m, dtype=float)),
        ):
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @classmethod
    def from_config(
        cls, cfg: MagnetsConfig, catalog: dict[str, MagnetSpec] | None = None
    ) -> SensorAssembly:
        return cls(
            magnet=get_magnet(cfg.magnet, catalog),
            separation_m=cfg.separation_m,
            br_T=cfg.br_T,
            misalignment_rad=math.radians(cfg.misalignment_deg),
            misalignment_azimuth_rad=math.radians(cfg.misalignment_azimuth_deg),
            sensor_offset_m=cfg.sensor_offset_m,
        )

    @property
    def center_z_m(self) -> float:
        """Height of the magnet centres above (and below) the midpoint, m."""
        return 0.5 * (self.separation_m + self.magnet.H_m)

    @property
    def outer_height_m(self) -> float:
        """Overall height from the top of the top magnet to the bottom of the bottom one, m."""
        return self.separation_m + 2.0 * self.magnet.H_m

    def field(self, points: FloatArray) -> FloatArray:
        """B (T) of the two magnets themselves at body-frame points (..., 3)."""
        d = np.asarray(points, dtype=float)[..., None, :] - self.centers  # (..., 2, 3)
        local = np.matmul(d[..., None, :], self.rotations)[..., 0, :]  # rows: Rᵀ d
        b_local = prism_field_local(local, self.half, self.polarization)
        b: FloatArray = np.matmul(self.rotations, b_local[..., None])[..., 0].sum(axis=-2)
        return b

    def field_at_sensor(self) -> FloatArray:
        """The assembly's own field at the magnetometer (zero when ideal), T."""
        return self.field(self.sensor)
