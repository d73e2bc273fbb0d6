"""What `pip install .` puts into site-packages: the virgort namespace only (no top-level
`hil` or `bench`, generic names that clash), and no package-data pattern without files.
The development tools still run from a checkout."""

from __future__ import annotations

import subprocess
import sys
import tomllib
import zipfile

import pytest

from tests.helpers import ROOT


def test_package_data_patterns_all_match_files():
    """Every `[tool.setuptools.package-data]` glob names at least one existing file."""
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())
    data = cfg["tool"]["setuptools"].get("package-data", {})
    missing = [f"{pkg}/{pat}" for pkg, pats in data.items() for pat in pats
               if not list((ROOT / pkg.replace(".", "/")).glob(pat))]
    assert missing == []


@pytest.mark.slow
def test_wheel_holds_only_the_virgort_namespace(built_wheel):
    """`pip wheel .` → top-level entries are `virgort/` and its dist-info, nothing else,
    and every module of the source tree is in it."""
    src, wheel = built_wheel.src, built_wheel.wheel
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names}
    assert {t for t in top if not t.endswith(".dist-info")} == {"virgort"}, sorted(top)
    sources = {str(p.relative_to(src)) for p in (src / "virgort").rglob("*.py")}
    assert sources <= set(names), sorted(sources - set(names))


@pytest.mark.parametrize("module", ["hil.mock_firmware", "bench"])
def test_dev_tools_run_from_the_checkout(module):
    """`python -m hil.mock_firmware` and `python -m bench` work from the repository root."""
    r = subprocess.run([sys.executable, "-m", module, "--help"], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "usage:" in r.stdout, r.stderr[-1000:]
