"""The parameters a remote operator may change while the robot runs, and the config
with what is derived from it (`Tuning`), replaced as one so a change is atomic."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from virgort.config import VirgoConfig, with_overrides
from virgort.control.avoidance import AvoidParams
from virgort.errors import ConfigError
from virgort.runtime.neighbours import RightOfWay
from virgort.runtime.safety import SafetyLimits

RUNTIME_PARAMS = (
    "controller.cruise_speed_mps",
    "controller.lookahead_max_m",
    "controller.waypoint_zone_m",
    "avoidance.enabled",
    "avoidance.stability_speed_mps",
    "avoidance.brake_decel_mps2",
    "avoidance.detour_m",
    "detector.threshold_ut",
    "detector.release_ut",
)


@dataclass(frozen=True, slots=True)
class Tuning:
    """The config, the protocol's parameters and the safety limits built from it."""

    cfg: VirgoConfig
    avoid: AvoidParams
    safety: SafetyLimits
    frontal: float  # rad, the detector's frontal half-sector (re-arming under a flag)
    right_of_way: RightOfWay | None  # None: off (robots meet by magnetic stop-turn-go)

    @classmethod
    def of(cls, cfg: VirgoConfig) -> Tuning:
        """Raises ConfigError when the protocol's parameters reject a combination."""
        avoid = AvoidParams.from_config(cfg.avoidance, cfg.controller, cfg.robot, cfg.drivetrain)
        return cls(cfg, avoid, SafetyLimits.from_config(cfg),
                   math.radians(cfg.detector.frontal_sector_deg),
                   RightOfWay.of(cfg.robot_id, cfg.right_of_way, cfg.controller.cruise_speed_mps))


def get_params(cfg: VirgoConfig) -> dict[str, Any]:
    out = {}
    for key in RUNTIME_PARAMS:
        section, name = key.split(".")
        out[key] = getattr(getattr(cfg, section), name)
    return out


def with_changes(tuning: Tuning, changes: dict[str, Any]) -> Tuning:
    """`tuning` with `changes` (dotted keys of RUNTIME_PARAMS) applied, or ConfigError
    naming the field, before anything is changed."""
    bad = [k for k in changes if k not in RUNTIME_PARAMS]
    if bad:
        raise ConfigError(
            f"not changeable at run time (allowed: {', '.join(RUNTIME_PARAMS)})",
            source="config set", field=bad[0],
        )
    nested: dict[str, dict[str, Any]] = {}
    for key, value in changes.items():
        section, name = key.split(".")
        nested.setdefault(section, {})[name] = value
    return Tuning.of(with_overrides(tuning.cfg, nested))  # raises ConfigError naming the field
