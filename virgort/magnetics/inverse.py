"""From a calibrated field change ΔB back to the obstacle: bearing (eq. 2), distance
from the magnitude law (eq. 6) and location (Fig. 17).

Pure functions on body-frame vectors in T; the detector calls them one sample at a time.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from virgort.units import CM, UT


def approach_angle(dB: ArrayLike) -> float:
    """Bearing α (rad, CCW from forward, in (−π, π]) of the obstacle: atan2(ΔBy, ΔBx).

    With both N faces inward ΔB points toward the obstacle (no sign flip); an obstacle
    to the right front gives α < 0.
    """
    b = np.asarray(dB, dtype=float)
    return math.atan2(float(b[1]), float(b[0]))


def k_si(k_ut_cm: float, n: float) -> float:
    """Convert k of |ΔB| = k·D^-n from µT·cm^n to T·m^n."""
    k: float = k_ut_cm * UT * CM**n  # float ** float is typed Any (it may be complex)
    return k


def k_ut_cm(k_si_value: float, n: float) -> float:
    """Convert k of |ΔB| = k·D^-n from T·m^n to µT·cm^n."""
    k: float = k_si_value / (UT * CM**n)
    return k


def magnitude_from_distance(distance_m: float, k: float, n: float) -> float:
    """|ΔB| (T) at `distance_m` by the law |ΔB| = k·D^-n, k in T·m^n."""
    mag: float = k * distance_m ** (-n)
    return mag


def distance_from_magnitude(mag_T: float, k: float, n: float) -> float:
    """Distance (m) to the obstacle surface from |ΔB| (T), inverting |ΔB| = k·D^-n.

    k in T·m^n (see `k_si`); D is what the law was fitted against (for the box model:
    distance to the nearest point of the obstacle surface). Returns inf for |ΔB| ≤ 0.
    """
    if mag_T <= 0.0:
        return math.inf
    d: float = (k / mag_T) ** (1.0 / n)
    return d


def locate(dB: ArrayLike, k: float, n: float) -> tuple[float, float]:
    """(x, y) in m, body frame, of the obstacle's nearest surface point from ΔB (T).

    The distance comes from the horizontal magnitude |(ΔBx, ΔBy)| (ΔBz is zero for the
    ideal assembly and only noise otherwise), the bearing from eq. (2).
    """
    b = np.asarray(dB, dtype=float)
    d = distance_from_magnitude(math.hypot(float(b[0]), float(b[1])), k, n)
    a = approach_angle(b)
    return d * math.cos(a), d * math.sin(a)


def fit_power_law(distance_m: ArrayLike, mag_T: ArrayLike) -> tuple[float, float]:
    """Least-squares fit of log|ΔB| = log k − n·log D; returns (k in T·m^n, n)."""
    d = np.asarray(distance_m, dtype=float)
    m = np.asarray(mag_T, dtype=float)
    slope, intercept = np.polyfit(np.log(d), np.log(m), 1)
    return float(math.exp(intercept)), float(-slope)
