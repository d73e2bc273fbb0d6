"""The laws (virgort/control/, virgort/detector/) import neither pydantic nor the config
module: their `from_config` adapters take config sections and read them by attribute
(review M4; validation lives in one place, the config)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from virgort.config import VirgoConfig
from virgort.control.avoidance import AvoidParams
from virgort.control.pure_pursuit import PursuitParams
from virgort.detector import DetectorParams

LAWS = ("virgort.control.kinematics", "virgort.control.pure_pursuit",
        "virgort.control.avoidance", "virgort.detector")


@pytest.mark.parametrize("module", LAWS)
def test_importing_a_law_loads_no_pydantic(module: str) -> None:
    """A fresh interpreter that imports the law has neither pydantic nor virgort.config
    in sys.modules."""
    code = textwrap.dedent(f"""
        import sys
        import {module}
        bad = sorted(m for m in sys.modules
                     if m.split(".")[0] == "pydantic" or m == "virgort.config")
        print(",".join(bad))
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "", f"{module} loads {r.stdout.strip()}"


def test_adapters_take_sections() -> None:
    """Each from_config is fed sections, never the whole VirgoConfig, and maps units."""
    cfg = VirgoConfig()
    av = AvoidParams.from_config(cfg.avoidance, cfg.controller, cfg.robot, cfg.drivetrain)
    assert av.pursuit == PursuitParams.from_config(cfg.controller, cfg.robot, cfg.drivetrain)
    assert av.max_decel == cfg.drivetrain.max_decel_mps2
    det = DetectorParams.from_config(cfg.detector)
    assert det.threshold == pytest.approx(cfg.detector.threshold_ut * 1e-6)
    assert det.frontal_sector == pytest.approx(1.5707963267948966)
