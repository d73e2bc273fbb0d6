"""The configuration: one pydantic model per component, loaded from TOML.

Defaults are the paper's hardware (Table 2) and the measured choices each field's
description names. `config/virgo.toml` is generated from these models (`virgort config
show`), so every key there is documented here once. Keys carry their unit in the name;
values are SI inside the program except where the name says otherwise (`_deg`, `_ut`,
`_cm`).

Load order: built-in defaults < `--config FILE` < each `--set section.key=value`.

Types are strict everywhere a user gives a value (files, `--set`, a scenario's `[set]`,
`config.set` over Zenoh): a string or a boolean is not a number, a number is not a
boolean; an integer is a valid float. Distances that steer the robot are at most
`MAX_STEER_M`; every maximum input age (and the start-up grace) is at most 2 s.

The package, by concept:

- `base`: `Section` (the base of every section), `CrossFieldError`, the shared limits;
- `robot`: `RobotConfig`, `MagnetsConfig`, `DetectorConfig`;
- `control`: `RatesConfig`, `ControllerConfig`, `AvoidanceConfig`, `DrivetrainConfig`,
  `SafetyConfig`, `RightOfWayConfig`;
- `plant`: `SimConfig`, `ZenohConfig`, `CommandsConfig`, `SerialConfig`;
- `model`: `VirgoConfig` and its cross-section checks;
- `loading`: reading TOML, `--set` overrides, strict validation, error messages;
- `writing`: `to_toml`, the documented TOML of `config/virgo.toml`.

Everything public is re-exported here: import from `virgort.config`.
"""

from virgort.config.base import MAX_AGE_S, MAX_STEER_M, CrossFieldError, Section
from virgort.config.control import (
    AvoidanceConfig,
    ControllerConfig,
    DrivetrainConfig,
    RatesConfig,
    RightOfWayConfig,
    SafetyConfig,
)
from virgort.config.loading import (
    apply_overrides,
    build_config,
    describe_error,
    load_config,
    merge,
    parse_override,
    read_toml,
    strict_json,
    with_overrides,
)
from virgort.config.model import VirgoConfig
from virgort.config.plant import CommandsConfig, SerialConfig, SimConfig, ZenohConfig
from virgort.config.robot import DetectorConfig, MagnetsConfig, RobotConfig
from virgort.config.writing import to_toml, toml_value

__all__ = [
    "MAX_AGE_S",
    "MAX_STEER_M",
    "AvoidanceConfig",
    "CommandsConfig",
    "ControllerConfig",
    "CrossFieldError",
    "DetectorConfig",
    "DrivetrainConfig",
    "MagnetsConfig",
    "RatesConfig",
    "RightOfWayConfig",
    "RobotConfig",
    "SafetyConfig",
    "Section",
    "SerialConfig",
    "SimConfig",
    "VirgoConfig",
    "ZenohConfig",
    "apply_overrides",
    "build_config",
    "describe_error",
    "load_config",
    "merge",
    "parse_override",
    "read_toml",
    "strict_json",
    "to_toml",
    "toml_value",
    "with_overrides",
]
