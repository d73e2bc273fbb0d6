"""`python -m bench --quick` is a smoke run: it writes no report unless a --doc path is
asked for, so docs/performance.md keeps the committed full-run figures."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import pytest

from bench.__main__ import DOC, doc_path
from tests.helpers import ROOT


@pytest.mark.parametrize(
    ("quick", "doc", "no_doc", "render", "expected"),
    [
        (True, None, False, None, None),
        (True, "x.md", False, None, Path("x.md")),
        (True, "x.md", True, None, None),
        (False, None, False, None, DOC),
        (False, None, True, None, None),
        (False, "x.md", False, None, Path("x.md")),
        (False, None, False, "r.json", DOC),
    ],
)
def test_where_the_report_goes(quick, doc, no_doc, render, expected):
    """Only a full run (or a re-render) writes docs/performance.md by default."""
    args = argparse.Namespace(quick=quick, doc=doc, no_doc=no_doc, render=render)
    assert doc_path(args) == expected


@pytest.mark.slow
def test_quick_run_leaves_docs_performance_md_alone():
    """A real `--quick` run of one section exits 0 and leaves the committed doc as it was."""
    before = DOC.read_bytes()
    r = subprocess.run([sys.executable, "-m", "bench", "--quick", "--only", "codecs"],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert DOC.read_bytes() == before
    assert "report written" not in r.stderr
