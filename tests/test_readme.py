"""The README's Quick start is what CI runs, and the commands it shows exist."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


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


def test_linked_docs_exist() -> None:
    """Every docs/ page the README links to is there."""
    text = (ROOT / "README.md").read_text()
    for link in set(re.findall(r"\]\((docs/[^)#]+)[^)]*\)", text)):
        assert (ROOT / link).is_file(), link
