"""Typing as the project ships it: `virgort/py.typed` goes into the wheel (PEP 561), and
plain `mypy` from the repository root checks the strict modules with every per-module
flag of `mypy --strict` (`strict = true` itself is global-only)."""

from __future__ import annotations

import subprocess
import sys
import tomllib
import zipfile

import pytest

from tests.helpers import ROOT

# The per-module flags `mypy --strict` turns on (warn_redundant_casts and
# warn_unused_configs are global-only and sit in [tool.mypy]).
STRICT_FLAGS = (
    "disallow_any_generics", "disallow_subclassing_any", "disallow_untyped_calls",
    "disallow_untyped_defs", "disallow_incomplete_defs", "check_untyped_defs",
    "disallow_untyped_decorators", "warn_unused_ignores", "warn_return_any",
    "no_implicit_reexport", "strict_equality", "extra_checks",
)
# The modules that must stay strict (issue 11, M6): the sans-IO codecs, the control
# laws, the detector, the magnetics, the configuration and the whole simulated plant
# (scenarios included).
STRICT_MODULES = (
    "virgort.units", "virgort.control.*", "virgort.detector.*",
    "virgort.magnetics.*", "virgort.serial.protocol",
    "virgort.transport.codec", "virgort.config", "virgort.config.*", "virgort.sim",
    "virgort.sim.*",
    # the runtime's records and pure steps (issue 11, R1)
    "virgort.runtime.journal", "virgort.runtime.drivetrain", "virgort.runtime.mission",
    "virgort.runtime.safety", "virgort.runtime.status", "virgort.runtime.params",
    "virgort.runtime.loops",
)


def _mypy() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mypy"]


def test_strict_modules_get_every_strict_flag() -> None:
    """Each strict module is in a `[[tool.mypy.overrides]]` that sets all of --strict's
    per-module flags, and the two global-only ones are on."""
    cfg = _mypy()
    assert cfg.get("warn_redundant_casts") is True
    assert cfg.get("warn_unused_configs") is True
    for module in STRICT_MODULES:
        hits = [o for o in cfg.get("overrides", [])
                if module in ([o["module"]] if isinstance(o["module"], str) else o["module"])]
        assert hits, f"{module} is not in any [[tool.mypy.overrides]]"
        flags = {k: v for o in hits for k, v in o.items()}
        missing = [f for f in STRICT_FLAGS if flags.get(f) is not True]
        assert missing == [], f"{module} lacks {missing}"


def test_py_typed_is_declared_as_package_data() -> None:
    """The marker exists and `[tool.setuptools.package-data]` carries it into the wheel."""
    assert (ROOT / "virgort" / "py.typed").is_file()
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "py.typed" in cfg["tool"]["setuptools"]["package-data"]["virgort"]


@pytest.mark.slow
def test_plain_mypy_from_the_root_is_clean() -> None:
    """`mypy` with the project's configuration (strict modules included) reports nothing."""
    import mypy  # a [test] dependency: missing is a broken install, not a skip

    assert mypy
    r = subprocess.run([sys.executable, "-m", "mypy"], cwd=ROOT, capture_output=True,
                       text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-1000:]


@pytest.mark.slow
def test_wheel_ships_py_typed(built_wheel) -> None:
    """`pip wheel .` puts `virgort/py.typed` into the wheel."""
    wheel = built_wheel.wheel
    assert "virgort/py.typed" in zipfile.ZipFile(wheel).namelist()
