"""Scenarios: start poses, waypoints, obstacles and sim settings in TOML, validated by
pydantic; they configure a run (`Scenario.config`) and build its `SimWorld`. `randomize`
makes fresh, reachable variants for batch runs. Format: docs/scenarios.md.

By concept: `model` (the pydantic models and `Scenario`), `layout` (the checks that
refuse a layout that can only fail), `files` (reading and writing scenario files) and
`variants` (`randomize`). Everything public is re-exported here: import from
`virgort.sim.scenario`.
"""

from virgort.sim.scenario.files import (
    load_scenario,
    parse_scenario,
    reproducible_toml,
    scenario_to_toml,
)
from virgort.sim.scenario.model import (
    ObstacleSpec,
    RobotEntry,
    RobotStart,
    Scenario,
    SimSection,
    Waypoint,
)
from virgort.sim.scenario.variants import randomize

__all__ = [
    "ObstacleSpec",
    "RobotEntry",
    "RobotStart",
    "Scenario",
    "SimSection",
    "Waypoint",
    "load_scenario",
    "parse_scenario",
    "randomize",
    "reproducible_toml",
    "scenario_to_toml",
]
