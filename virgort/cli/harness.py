"""The scenario harness moved to `virgort.harness` (issue 11: it is wiring that tests and
bench use, not CLI); this module keeps the old import path."""

from __future__ import annotations

from virgort.harness import SCENARIO_DIR as SCENARIO_DIR
from virgort.harness import SCENARIO_KEYS as SCENARIO_KEYS
from virgort.harness import RobotOutcome as RobotOutcome
from virgort.harness import ScenarioResult as ScenarioResult
from virgort.harness import load_and_run as load_and_run
from virgort.harness import run_scenario as run_scenario
from virgort.harness import scenario_config as scenario_config
from virgort.harness import shipped_scenario as shipped_scenario
from virgort.harness import split_overrides as split_overrides
