"""The detector's parameters in SI, built once from the `detector` config section.

The config section validates every value (ranges, release < threshold, admit <
threshold); this record only converts µT to T and degrees to radians, so the parts
never see a unit of the edge. Imports no pydantic: the section is read by attribute.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from virgort.magnetics import inverse
from virgort.units import UT

if TYPE_CHECKING:
    from virgort.config import DetectorConfig


@dataclass(frozen=True, slots=True)
class DetectorParams:
    """Everything the detector needs, SI (T, rad) and in samples."""

    window_samples: int  # reference window length
    lag_samples: int  # newest samples kept out of the window
    smooth_samples: int  # samples averaged for |ΔB|
    alpha_samples: int  # samples averaged for the bearing α
    threshold: float  # T, |ΔB| that raises the flag (plus the margin)
    release: float  # T, |ΔB| below which it clears (plus the margin)
    admit: float  # T, smoothed |ΔB| at or above which a sample is held out
    min_run: int  # consecutive samples over threshold to raise
    frontal_sector: float  # rad, half-angle of the gated sector ahead
    robot_sector: float  # rad, half-angle around straight behind (robot or steel)
    vertical_axis: bool  # count ΔBz in |ΔB|
    max_field: float  # T, a component beyond this rejects the sample
    compensate_yaw: bool  # learn and remove the Earth field's rotation
    earth_prior: complex  # T, world-frame horizontal Earth field x + iy
    earth_prior_weight: float  # samples of full yaw spread
    earth_bound: float  # T, largest error of the prior
    noise: float  # T, 1σ per axis, for the split's uncertainty
    earth_memory_samples: int  # forgetting time of the split
    fit_k: float  # T·m^n, distance law |ΔB| = k·D^-n (eq. 6)
    fit_n: float  # exponent n
    hold_max_samples: int  # maximum age of the reference
    max_flag_samples: int  # a flag held longer re-bases the reference

    @classmethod
    def from_config(cls, cfg: DetectorConfig) -> DetectorParams:
        prior = cfg.earth_prior_ut or (0.0, 0.0)
        return cls(
            window_samples=cfg.window_samples,
            lag_samples=cfg.lag_samples,
            smooth_samples=cfg.smooth_samples,
            alpha_samples=cfg.alpha_samples,
            threshold=cfg.threshold_ut * UT,
            release=cfg.release_ut * UT,
            admit=cfg.admit_ut * UT,
            min_run=cfg.min_run,
            frontal_sector=math.radians(cfg.frontal_sector_deg),
            robot_sector=math.radians(cfg.robot_sector_deg),
            vertical_axis=cfg.vertical_axis,
            max_field=cfg.max_field_ut * UT,
            compensate_yaw=cfg.compensate_yaw,
            earth_prior=complex(prior[0], prior[1]) * UT,
            earth_prior_weight=cfg.earth_prior_weight_samples,
            earth_bound=cfg.earth_bound_ut * UT,
            noise=cfg.noise_ut * UT,
            earth_memory_samples=cfg.earth_memory_samples,
            fit_k=inverse.k_si(cfg.fit_k_ut_cm3, cfg.fit_n),
            fit_n=cfg.fit_n,
            hold_max_samples=cfg.hold_max_samples,
            max_flag_samples=cfg.max_flag_samples,
        )
