"""`python -m hil.mock_firmware` without --link keeps its pty symlink in a temp dir of its
own, and leaves nothing behind in the temp dir on any way out."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from tests.helpers import ROOT

pytestmark = pytest.mark.hil


def _firmware(tmp: Path, *args: str) -> subprocess.Popen:
    env = {**os.environ, "TMPDIR": str(tmp)}  # tempfile.mkdtemp honours TMPDIR
    return subprocess.Popen([sys.executable, "-m", "hil.mock_firmware", *args], cwd=ROOT,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_temp_dir_is_removed_when_signalled(tmp_path, sig):
    """The pty link's temp dir exists while the firmware runs and is gone after `sig`."""
    fw = _firmware(tmp_path)
    try:
        link = Path(fw.stdout.readline().strip())
        assert link.parent.parent == tmp_path and link.is_symlink()
        fw.send_signal(sig)
        _, err = fw.communicate(timeout=10)
    finally:
        fw.kill()
    assert fw.returncode == 0, err
    assert list(tmp_path.iterdir()) == []


def test_nothing_is_left_when_start_up_fails(tmp_path):
    """A refused start (here a scenario file that does not exist) leaves no temp dir."""
    fw = _firmware(tmp_path, "--scenario", str(tmp_path / "missing.toml"))
    _, err = fw.communicate(timeout=30)
    assert fw.returncode == 2, err
    assert list(tmp_path.iterdir()) == []
