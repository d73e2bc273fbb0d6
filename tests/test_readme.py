"""The README's Quick start is what CI runs, and the commands it shows exist."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.helpers import ROOT


def _quick_start() -> list[str]:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Quick start", 1)[1]
    block = re.search(r"```bash\n(.*?)```", section, re.S)
    assert block, "no code block in the Quick start"
    return [ln for ln in block.group(1).splitlines() if ln.strip()]


def test_quick_start_has_exactly_two_commands_demo_and_tests() -> None:
    """Quick start = one command that installs and runs the demo, one for the tests."""
    lines = _quick_start()
    assert len(lines) == 2
    assert "pip install" in lines[0] and "virgort demo" in lines[0]
    assert "pip install" in lines[1] and "pytest" in lines[1]


def test_ci_runs_the_readme_test_command_verbatim() -> None:
    """.ci/run runs exactly the README's test command."""
    ci = (ROOT / ".ci" / "run").read_text()
    assert f"TEST_CMD='{_quick_start()[1]}'" in ci


# Stubs for `.ci/run` in a scratch copy of the repository: `python3 -m venv` makes a
# "venv" whose activate puts fake `pip` and `python` first on PATH; every call is logged,
# and the fake pytest prints STUB_SUMMARY and exits with STUB_RC.
_STUB_PYTHON3 = """#!/bin/sh
echo "python3 $*" >> "$STUB_LOG"
if [ "$1" = "-m" ] && [ "$2" = "venv" ]; then
  for d; do :; done
  mkdir -p "$d/bin"
  echo 'PATH="$STUB_BIN:$PATH"; export PATH' > "$d/bin/activate"
fi
"""
_STUB_PIP = """#!/bin/sh
echo "pip $*" >> "$STUB_LOG"
"""
_STUB_PYTHON = """#!/bin/sh
echo "python $*" >> "$STUB_LOG"
if [ "$1" = "-m" ] && [ "$2" = "pytest" ]; then
  echo "$STUB_SUMMARY"
  exit "$STUB_RC"
fi
"""


def _run_ci_with_stub(tmp_path: Path, rc: int, summary: str) -> tuple[int, list[str], str]:
    repo = tmp_path / "repo"
    (repo / ".ci").mkdir(parents=True)
    for name in ("run", "min-tests"):
        shutil.copy2(ROOT / ".ci" / name, repo / ".ci" / name)
    stubs, venv_bin = tmp_path / "stubs", tmp_path / "venv-bin"
    stubs.mkdir()
    venv_bin.mkdir()
    for where, name, text in ((stubs, "python3", _STUB_PYTHON3), (venv_bin, "pip", _STUB_PIP),
                              (venv_bin, "python", _STUB_PYTHON)):
        (where / name).write_text(text)
        (where / name).chmod(0o755)
    log = tmp_path / "calls.log"
    env = {**os.environ, "PATH": f"{stubs}:{os.environ['PATH']}", "STUB_LOG": str(log),
           "STUB_BIN": str(venv_bin), "STUB_RC": str(rc), "STUB_SUMMARY": summary}
    res = subprocess.run(["bash", str(repo / ".ci" / "run")], env=env, capture_output=True,
                         text=True, timeout=60)
    return res.returncode, log.read_text().splitlines(), res.stdout + res.stderr


def _floor() -> int:
    return int((ROOT / ".ci" / "min-tests").read_text().strip())


def test_ci_floor_is_kept_in_the_repository() -> None:
    """.ci/min-tests holds the floor: a number somewhat below today's test count (within
    80 % of what pytest collects now, so a lost test file is noticed)."""
    res = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q",
                          "-p", "no:cacheprovider"], cwd=ROOT, capture_output=True,
                         text=True, timeout=300)
    m = re.search(r"(\d+) tests? collected", res.stdout)
    assert m, res.stdout[-500:]
    collected = int(m.group(1))
    assert 0.8 * collected <= _floor() < collected, (_floor(), collected)


@pytest.mark.parametrize(
    ("rc", "summary", "ok"),
    [
        (0, f"{_floor() + 30} passed, 2 skipped in 200.00s", True),
        (1, f"3 failed, {_floor() + 30} passed in 200.00s", False),   # a failing test
        (2, "1 error in 2.00s", False),                               # a collection error
        (5, "no tests ran in 0.01s", False),                          # nothing collected
        (0, "12 passed in 1.00s", False),                             # below the floor
        (0, f"{_floor() - 1} passed in 1.00s", False),                # just below it
        (0, "", False),                                               # no summary at all
    ],
)
def test_ci_runs_the_readme_command_and_propagates_failure(tmp_path, rc, summary, ok) -> None:
    """`.ci/run` (against stub pip/python) makes its venv with --clear, runs the README's
    Quick start test command (the install, then pytest), and exits non-zero when the
    tests fail, when none were collected and when fewer than the floor passed."""
    code, calls, out = _run_ci_with_stub(tmp_path, rc, summary)
    assert (code == 0) is ok, (code, out)
    assert calls[0].startswith("python3 -m venv --clear "), calls
    # The README's command: `pip install -q -e ".[test]" && python -m pytest -q`, run.
    cmd = _quick_start()[1]
    assert cmd == 'pip install -q -e ".[test]" && python -m pytest -q'
    assert "pip install -q -e .[test]" in calls
    assert calls[-1] == "python -m pytest -q", calls
    assert calls.index("pip install -q -e .[test]") < len(calls) - 1


def test_linked_docs_exist() -> None:
    """Every docs/ page the README links to is there."""
    text = (ROOT / "README.md").read_text()
    for link in set(re.findall(r"\]\((docs/[^)#]+)[^)]*\)", text)):
        assert (ROOT / link).is_file(), link
