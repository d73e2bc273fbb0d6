"""The robot's own sections: its mechanics, the magnet assembly, the detector."""

from __future__ import annotations

import math

from pydantic import Field, model_validator

from virgort.config.base import CrossFieldError, Section


class RobotConfig(Section):
    """The VIRGO robot's mechanics (paper Table 2)."""

    shell_radius_m: float = Field(0.03, gt=0, description="Shell radius, m.")
    wheel_diameter_m: float = Field(0.010, gt=0, description="Drive wheel diameter, m.")
    track_m: float = Field(0.030, gt=0, description="Distance between the two wheels, m.")
    motor_max_rpm: float = Field(
        119.0, gt=0, description="Wheel speed limit after the 112:1 gearbox, rev/min."
    )

    @property
    def max_wheel_speed_mps(self) -> float:
        """Wheel surface speed at the motor's limit, m/s (≈ 0.062)."""
        return self.motor_max_rpm / 60.0 * math.pi * self.wheel_diameter_m

    @property
    def diameter_m(self) -> float:
        return 2.0 * self.shell_radius_m


class MagnetsConfig(Section):
    """The sensor assembly: two identical square magnets, N faces inward, sensor midway."""

    magnet: str = Field(
        "d", description="Catalogue name of the magnet (`virgort design catalog`)."
    )

    separation_m: float = Field(
        0.04, gt=0, description="Gap W between the two inner pole faces, m."
    )
    br_T: float = Field(
        1.32, gt=0, description="Remanence, T (1.32 reproduces the paper's Table 1)."
    )
    misalignment_deg: float = Field(
        0.0, ge=0, le=20, description="Tilt of the top magnet's axis (imperfection), deg."
    )
    misalignment_azimuth_deg: float = Field(
        0.0, ge=-180, le=180,
        description="Bearing toward which the tilted top magnet's axis leans, deg.",
    )
    sensor_offset_m: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="Magnetometer position error from the midpoint, m."
    )


class DetectorConfig(Section):
    """Obstacle detection from the calibrated field (sample − moving reference)."""

    window_samples: int = Field(
        80, ge=2, le=10000, description="Moving-window length for the reference field, samples."
    )
    lag_samples: int = Field(
        40, ge=0, le=10000,
        description="Newest samples kept out of the reference window, samples.",
    )
    smooth_samples: int = Field(
        6, ge=1, le=100, description="Samples averaged before thresholding (noise), samples."
    )
    alpha_samples: int = Field(
        16, ge=1, le=1000,
        description="Samples averaged for the reported approach angle α, samples.",
    )
    threshold_ut: float = Field(
        25.0, gt=0, description="|ΔB| above which a sample counts as an obstacle, µT."
    )
    release_ut: float = Field(
        15.0, gt=0, description="|ΔB| below which the flag clears (hysteresis), µT."
    )
    admit_ut: float = Field(
        12.0, gt=0,
        description="Smoothed |ΔB| at or above which a sample is kept out of the reference, µT.",
    )
    min_run: int = Field(
        3, ge=1, le=1000,
        description="Consecutive samples over threshold to raise the flag, samples.",
    )
    # ±90°: the whole half ahead. With ±60° a box met at a grazing angle (its face
    # seen at 60–80° off the heading) was never flagged and was side-swiped.
    frontal_sector_deg: float = Field(
        90.0, gt=0, le=180, description="Half-angle of the sector ahead that is gated in, deg."
    )
    fit_k_ut_cm3: float = Field(
        5200.0, gt=0, description="Distance law |ΔB| = k·D^-n: k in µT·cm^n (paper eq. 6)."
    )
    fit_n: float = Field(3.0, gt=0, description="Distance law exponent n (paper eq. 6), 1.")
    max_field_ut: float = Field(
        5000.0, gt=0,
        description="A reading beyond this on any axis is rejected as corrupt (the MAG3110 "
        "spans ±1000), µT.",
    )
    vertical_axis: bool = Field(
        False, description="Count the vertical component in |ΔB| (off: it only adds noise)."
    )
    compensate_yaw: bool = Field(
        True, description="Remove the Earth field's rotation in the body frame using IMU yaw."
    )
    earth_prior_ut: tuple[float, float] | None = Field(
        None,
        description="Horizontal Earth field in the world frame (x, y) trusted until turns "
        "reveal it, µT; unset: learnt from the first turns.",
    )
    earth_prior_weight_samples: float = Field(
        40.0, gt=0,
        description="Weight of earth_prior_ut, in samples of full yaw spread, samples.",
    )
    earth_bound_ut: float = Field(
        60.0, ge=0,
        description="Largest error of earth_prior_ut (its whole magnitude when unset): "
        "until turns reveal the split, detection allows for it, µT.",
    )
    noise_ut: float = Field(
        10.0, ge=0,
        description="Magnetometer noise assumed for the split's uncertainty, 1σ per axis, µT.",
    )
    earth_memory_samples: int = Field(
        24000, ge=100, le=10_000_000,
        description="Forgetting time of the body-fixed/world-fixed field split, samples.",
    )
    hold_max_samples: int = Field(
        800, ge=1,
        description="Maximum age of the reference, flags or not: when half its window is "
        "older than this, it is dropped and re-warms at the next unflagged sample (a lasting "
        "change of background, or a field absorbed while passing steel), samples.",
    )
    max_flag_samples: int = Field(
        2400, ge=1,
        description="A flag held longer than this re-bases the reference, samples.",
    )
    robot_sector_deg: float = Field(
        60.0, ge=0, le=90,
        description="A reading within this half-angle of straight *behind* is taken as "
        "another robot's magnet assembly ahead (its field points away from it), deg; "
        "0 turns this off.",
    )

    @model_validator(mode="after")
    def _hysteresis(self) -> DetectorConfig:
        if self.threshold_ut >= self.max_field_ut:
            raise CrossFieldError(
                "threshold_ut", f"{self.threshold_ut} µT must be below max_field_ut "
                f"({self.max_field_ut} µT): a larger change is never read, detection is off")
        if self.release_ut >= self.threshold_ut:
            raise CrossFieldError("release_ut", f"{self.release_ut} µT must be below "
                                  f"threshold_ut ({self.threshold_ut} µT)")
        if self.admit_ut >= self.threshold_ut:
            raise CrossFieldError("admit_ut", f"{self.admit_ut} µT must be below "
                                  f"threshold_ut ({self.threshold_ut} µT)")
        return self
