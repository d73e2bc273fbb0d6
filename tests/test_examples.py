"""Every script in examples/ runs against `virgort sim` + `virgort run` on loopback and
asserts its own outcome (its exit status); as zenoh-python's examples check, one test
runs each. The avoidance example gets a sim with its obstacle scenario."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator

import pytest

from tests.helpers import ROOT, Procs, ready

pytestmark = [pytest.mark.zenoh, pytest.mark.slow]

EXAMPLES = sorted(p.name for p in (ROOT / "examples").glob("*.py"))
ARGS = {"watch_fleet.py": ["--robots", "r1,r2"]}


@pytest.fixture(scope="module")
def fleet() -> Iterator[Procs]:
    p = Procs("r1", sim_args=["--robot", "r2"], run_args=["--robot", "r2"])
    for rid in ("r1", "r2"):
        ready(p, rid)
    yield p
    p.close()


def _run(p: Procs, name: str, timeout: float = 180.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(ROOT / "examples" / name), "--connect",
         f"tcp/127.0.0.1:{p.port}", "--robot", "r1", *ARGS.get(name, [])],
        cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def test_the_examples_are_the_ones_checked_here() -> None:
    assert EXAMPLES == ["avoid_obstacle.py", "drive_square.py", "react_to_estop.py",
                        "tune_while_driving.py", "watch_fleet.py"]


@pytest.mark.parametrize("name", [n for n in EXAMPLES if n != "avoid_obstacle.py"])
def test_example_runs_and_asserts_its_outcome(fleet: Procs, name: str) -> None:
    r = _run(fleet, name)
    assert r.returncode == 0, f"{name}:\n{r.stdout}\n{r.stderr[-3000:]}"
    assert r.stdout.strip(), name


def test_avoid_obstacle_example() -> None:
    scenario = str(ROOT / "examples" / "obstacle.toml")
    p = Procs("r1", sim_args=["--scenario", scenario])
    try:
        ready(p)
        r = _run(p, "avoid_obstacle.py")
        assert r.returncode == 0, f"{r.stdout}\n{r.stderr[-3000:]}"
        assert "obstacle at" in r.stdout and "→ turning" in r.stdout, r.stdout
    finally:
        p.close()
