"""Shared fixtures. The plain helpers they build on are in `tests/helpers.py`.

- `procs`: a factory of `helpers.Procs` (`virgort sim` + `virgort run` on a private
  loopback endpoint); every one made is killed at the end of the test.
- `zenoh_pair`: two open Zenoh sessions on loopback (127.0.0.1, multicast scouting off),
  the first listening on a free port and the second connected to it.
- `built_wheel`: `pip wheel` of a clean copy of the checkout, built once per session.
"""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import zenoh

from tests.helpers import ROOT, Procs, closing_all
from virgort.transport.session import free_tcp_port, loopback_pair, open_session


@pytest.fixture
def procs() -> Iterator[Callable[..., Procs]]:
    with closing_all(Procs) as make:
        yield make


@pytest.fixture
def zenoh_pair() -> Iterator[tuple[zenoh.Session, zenoh.Session]]:
    a, b = loopback_pair(free_tcp_port())
    with open_session(a) as sa, open_session(b) as sb:
        yield sa, sb


@dataclasses.dataclass(frozen=True)
class BuiltWheel:
    src: Path  # the clean copy it was built from
    wheel: Path


@pytest.fixture(scope="session")
def built_wheel(tmp_path_factory: pytest.TempPathFactory) -> BuiltWheel:
    tmp = tmp_path_factory.mktemp("wheel")
    # A clean copy: setuptools packs stale files left in an old build/ into the wheel.
    src = tmp / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        "build", "*.egg-info", ".git", ".*cache", ".hypothesis", ".ci-venv", "__pycache__"))
    out = tmp / "dist"
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w",
                        str(out), str(src)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    (wheel,) = out.glob("virgort-*.whl")
    return BuiltWheel(src, wheel)
