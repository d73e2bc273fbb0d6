"""Section 4.1 in simulation: a steel cube approaches the sensor along designed angles,
the bearing is recovered with eq. (2) and the magnitude law (6) is refitted.

Also the fit that produced the box model's constants. Seeded and deterministic; the
random generator is passed in, no clock or I/O. `virgort design calibrate` prints it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from virgort.magnetics.assembly import SensorAssembly
from virgort.magnetics.catalog import CATALOG, MagnetSpec
from virgort.magnetics.inverse import approach_angle, fit_power_law, k_si, k_ut_cm, locate
from virgort.magnetics.obstacles import BOX_REF_SIZE_M, box_distortion, wall_distortion

PAPER_K_UT_CM3 = 5200.0
PAPER_N = 3.0
DESIGNED_DEG = (-45.0, -20.0, 0.0, 20.0, 45.0)
DISTANCES_M = tuple(np.round(np.arange(3.5, 8.0 + 1e-9, 0.5) * 0.01, 6))


def fit_box_model(
    assembly: SensorAssembly | None = None,
    distances_m: Sequence[float] = DISTANCES_M,
    k_ut_cm3: float = PAPER_K_UT_CM3,
    n: float = PAPER_N,
) -> tuple[float, float]:
    """(gain, exponent) with which gain·(D/1 cm)^exponent times the wall image of a
    face-on cube equals k·D^-n in the least-squares-log sense (obstacles.BOX_GAIN)."""
    asm = assembly or SensorAssembly(CATALOG["d"], 0.04)
    d = np.asarray(distances_m, dtype=float)
    wall = np.array([np.linalg.norm(wall_distortion(asm, float(x), 0.0)) for x in d])
    ratio = k_si(k_ut_cm3, n) * d ** (-n) / wall
    slope, intercept = np.polyfit(np.log(d / 0.01), np.log(ratio), 1)
    return float(math.exp(intercept)), float(slope)


@dataclass(frozen=True)
class CalibrationSetup:
    """What the simulated calibration rig does (defaults: the paper's rig, our robot)."""

    magnet: str = "d"
    separation_m: float = 0.04
    br_T: float = 1.32
    box_size_m: float = BOX_REF_SIZE_M
    designed_deg: tuple[float, ...] = DESIGNED_DEG
    distances_m: tuple[float, ...] = DISTANCES_M
    # 1.5 µT per axis is about the paper's 10 µT peak-to-peak noise floor (±3σ).
    noise_ut: float = 1.5
    samples_per_point: int = 80  # one second at the MAG3110's 80 Hz, averaged
    reference_samples: int = 400  # obstacle far away, before each approach
    misalignment_deg: float = 1.5  # top magnet's axis leans this much …
    misalignment_azimuth_deg: float = 30.0  # … toward this bearing
    sensor_offset_m: tuple[float, float, float] = (0.0005, -0.0003, 0.0002)
    seed: int = 1

    def assembly(self, magnet: MagnetSpec | None = None) -> SensorAssembly:
        """The imperfect assembly; `magnet` overrides the built-in catalogue lookup."""
        return SensorAssembly(
            magnet or CATALOG[self.magnet],
            self.separation_m,
            br_T=self.br_T,
            misalignment_rad=math.radians(self.misalignment_deg),
            misalignment_azimuth_rad=math.radians(self.misalignment_azimuth_deg),
            sensor_offset_m=self.sensor_offset_m,
        )


@dataclass(frozen=True)
class AngleResult:
    designed_deg: float
    detected_deg: tuple[float, ...]  # one per distance
    magnitude_ut: tuple[float, ...]
    located_xy_cm: tuple[tuple[float, float], ...]

    @property
    def mean_detected_deg(self) -> float:
        return float(np.mean(self.detected_deg))

    @property
    def errors_deg(self) -> np.ndarray:
        return np.abs(np.asarray(self.detected_deg) - self.designed_deg)

    def to_json(self) -> dict[str, float]:
        err = self.errors_deg
        return {
            "designed_deg": self.designed_deg,
            "mean_detected_deg": round(self.mean_detected_deg, 4),
            # Table 3: error as a percentage of the 90° calibration range.
            "mean_error_pct": round(float(err.mean()) / 90.0 * 100.0, 4),
            "max_error_deg": round(float(err.max()), 4),
        }


@dataclass(frozen=True)
class CalibrationResult:
    setup: CalibrationSetup
    angles: tuple[AngleResult, ...]
    k_ut_cm: float
    n: float
    extra: dict[str, float] = field(default_factory=dict)

    @property
    def max_error_deg(self) -> float:
        return max(float(a.errors_deg.max()) for a in self.angles)

    def to_json(self) -> dict[str, object]:
        s = self.setup
        return {
            "magnet": s.magnet,
            "separation_cm": round(s.separation_m * 100.0, 6),
            "box_size_cm": round(s.box_size_m * 100.0, 6),
            "distances_cm": [round(d * 100.0, 6) for d in s.distances_m],
            "noise_ut": s.noise_ut,
            "samples_per_point": s.samples_per_point,
            "misalignment_deg": s.misalignment_deg,
            "sensor_offset_mm": [round(v * 1000.0, 6) for v in s.sensor_offset_m],
            "seed": s.seed,
            "angles": [a.to_json() for a in self.angles],
            "max_error_deg": round(self.max_error_deg, 4),
            "k": round(self.k_ut_cm, 3),
            "k_unit": f"uT*cm^{self.n:.3f}",
            "n": round(self.n, 4),
        }


def run_calibration(
    setup: CalibrationSetup | None = None, magnet: MagnetSpec | None = None
) -> CalibrationResult:
    """Simulate the rig: for each designed angle and distance, average noisy samples
    with the cube face-on at that bearing, subtract an averaged no-obstacle reference,
    take eq. (2)'s bearing; then fit |ΔB| = k·D^-n over all points (D to the face)."""
    s = setup or CalibrationSetup()
    asm = s.assembly(magnet)
    rng = np.random.default_rng(s.seed)
    sigma = s.noise_ut * 1e-6
    # Earth field plus the assembly's own bias: constant, so the reference removes it.
    background = np.array([30e-6, 0.0, -40e-6]) + asm.field_at_sensor()
    h = 0.5 * s.box_size_m
    results = []
    all_d: list[float] = []
    all_m: list[float] = []
    for deg in s.designed_deg:
        a = math.radians(deg)
        ref = background + rng.normal(0.0, sigma, (s.reference_samples, 3)).mean(axis=0)
        det, mag = [], []
        for d in s.distances_m:
            centre = ((d + h) * math.cos(a), (d + h) * math.sin(a))
            true = background + box_distortion(asm, centre, s.box_size_m, a)
            meas = true + rng.normal(0.0, sigma, (s.samples_per_point, 3)).mean(axis=0)
            db = meas - ref
            det.append(math.degrees(approach_angle(db)))
            mag.append(float(np.hypot(db[0], db[1])))
        results.append((deg, det, mag))
        all_d.extend(s.distances_m)
        all_m.extend(mag)
    k, n = fit_power_law(all_d, all_m)
    angles = []
    for deg, det, mag in results:
        xy = [locate(np.array([m * math.cos(math.radians(t)), m * math.sin(math.radians(t))]),
                     k, n) for t, m in zip(det, mag, strict=True)]
        angles.append(
            AngleResult(
                deg, tuple(det), tuple(m * 1e6 for m in mag),
                tuple((x * 100.0, y * 100.0) for x, y in xy),
            )
        )
    return CalibrationResult(s, tuple(angles), k_ut_cm(k, n), n)
