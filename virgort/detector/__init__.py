"""The obstacle detector (paper §2.3): calibrated field = sample − moving reference.

The sensing task feeds it one `MagSample` at a time and publishes the `Detection` it
returns; it owns no clock and does no I/O. Design and figures: docs/detector.md. The
parts: `params` (SI parameters from the config section), `earth` (the Earth-field
split), `reference` (the lagged reference window and the moving means), `flags` (the
flag, and steel behind or a robot ahead), `detector` (their composition).
"""

from virgort.detector.detector import Detector, DetectorStats
from virgort.detector.earth import EarthSplit, earth_uncertainty, split_earth
from virgort.detector.flags import (
    ROBOT_GROWTH,
    ROBOT_GROWTH_SAMPLES,
    ROBOT_MIN_FORWARD_MPS,
    STEEL_MEMORY_SAMPLES,
    Change,
    FlagState,
    RearRule,
)
from virgort.detector.params import DetectorParams
from virgort.detector.reference import LaggedReference, MovingMean

__all__ = [
    "ROBOT_GROWTH",
    "ROBOT_GROWTH_SAMPLES",
    "ROBOT_MIN_FORWARD_MPS",
    "STEEL_MEMORY_SAMPLES",
    "Change",
    "Detector",
    "DetectorParams",
    "DetectorStats",
    "EarthSplit",
    "FlagState",
    "LaggedReference",
    "MovingMean",
    "RearRule",
    "earth_uncertainty",
    "split_earth",
]
