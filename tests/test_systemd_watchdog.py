"""The shipped runtime unit under a real systemd manager: `virgort@` stays `activating`
(STATUS "waiting for its plant") until a plant is up, then `active`; frozen mid-motion
(SIGSTOP) it is killed by systemd's watchdog (Result=watchdog, faulthandler's stacks in
its log) and restarted (NRestarts=1, a new MainPID, active again), and the plant's own
200 ms watchdog has stopped the wheels long before the kill.

Skipped unless a systemd user manager answers `systemctl --user` (XDG_RUNTIME_DIR; marker
`systemd`). Where systemd is not PID 1 (a container), `hil/user_systemd.sh` starts
one in a private cgroup and mount namespace. The unit is the shipped one with ExecStart
pointed at this checkout, logs to a file (no journald), and without the options a
manager that is not PID 1 in a container cannot apply (listed in CONTAINER_CANNOT; the
full hardening is rated offline by test_systemd_units.py).
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.helpers import RELAX, ROOT, Procs, Watch, ready, wait

pytestmark = [pytest.mark.systemd, pytest.mark.zenoh, pytest.mark.slow]

ROBOT = "wd1"
UNIT = f"virgort@{ROBOT}.service"
# Mounts of /proc/sys, /sys/fs/cgroup, kernel logs, /home, a private /proc: refused
# (226/NAMESPACE) or hiding the notify socket in the container this was written in.
CONTAINER_CANNOT = ("ProtectHome", "ProtectKernelTunables", "ProtectKernelLogs",
                    "ProtectControlGroups", "ProtectProc", "ProcSubset")


def _systemctl(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["systemctl", "--user", *args], capture_output=True, text=True,
                          timeout=30)


def _show(*props: str) -> dict[str, str]:
    out = _systemctl("show", UNIT, *(f"-p{p}" for p in props)).stdout
    return dict(line.split("=", 1) for line in out.splitlines() if "=" in line)


def _manager() -> bool:
    if shutil.which("systemctl") is None or not os.environ.get("XDG_RUNTIME_DIR"):
        return False
    try:
        return _systemctl("show", "-pVersion").returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


@pytest.fixture
def unit(tmp_path: Path):
    """The shipped unit installed as a runtime unit of the user manager; its log file."""
    if not _manager():
        pytest.skip("no systemd user manager (see hil/user_systemd.sh)")
    where = Path(os.environ["XDG_RUNTIME_DIR"]) / "systemd" / "user"
    where.mkdir(parents=True, exist_ok=True)
    log = tmp_path / "run.log"
    text = (ROOT / "config" / "systemd" / "virgort.service").read_text()
    for key in (*CONTAINER_CANNOT, "User", "Group", "ReadOnlyPaths"):
        text = re.sub(rf"(?m)^{key}=.*$", "", text)
    yield where / "virgort@.service", text, log
    _systemctl("stop", UNIT)
    _systemctl("reset-failed", UNIT)
    (where / "virgort@.service").unlink(missing_ok=True)
    _systemctl("daemon-reload")


def test_a_frozen_runtime_is_killed_by_the_watchdog_and_restarted(unit):
    path, text, log = unit
    p = Procs(ROBOT, sim=False, run=False)
    try:
        argv = [sys.executable, "-m", "virgort", "run", "--robot", "%i", *RELAX, *p.common,
                "--log-level", "info"]
        text = re.sub(r"(?m)^ExecStart=.*$", "ExecStart=" + shlex.join(argv), text)
        text = re.sub(r"(?m)^WorkingDirectory=.*$", f"WorkingDirectory={ROOT}", text)
        text = text.replace("[Service]\n", f"[Service]\nStandardOutput=append:{log}\n"
                            f"StandardError=append:{log}\n", 1)
        path.write_text(text)
        assert _systemctl("daemon-reload").returncode == 0
        assert _systemctl("start", "--no-block", UNIT).returncode == 0

        # No plant: activating, saying what it waits for.
        assert wait(lambda: "waiting for its plant" in _show("StatusText")["StatusText"], 20)
        time.sleep(1.0)
        assert _show("ActiveState")["ActiveState"] == "activating"
        p.start_sim()
        assert wait(lambda: _show("ActiveState")["ActiveState"] == "active", 20), _show(
            "ActiveState", "SubState", "StatusText")
        first = _show("MainPID", "NRestarts")
        assert first["NRestarts"] == "0"

        with p.session() as s:
            w = Watch(s, ROBOT)
            ready(p)
            assert p.cmd("goto", "0.6", "0.0").returncode == 0
            assert wait(w.moving, 10), "robot never moved"
            t0 = time.monotonic()
            os.kill(int(first["MainPID"]), signal.SIGSTOP)
            results = []
            assert wait(lambda: results.append(_show("Result", "SubState")) or
                        results[-1]["Result"] == "watchdog", 10, step=0.05), results[-3:]
            t_kill = time.monotonic() - t0
            wd = w.watchdog_stop_after(t0)
        assert wait(lambda: _show("ActiveState")["ActiveState"] == "active"
                    and _show("NRestarts")["NRestarts"] == "1", 30), _show(
            "ActiveState", "SubState", "StatusText", "NRestarts")
        again = _show("MainPID")
        t_back = time.monotonic() - t0
    finally:
        p.close()
    out = log.read_text()
    print(f"\nsystemd: watchdog kill {t_kill:.2f} s after SIGSTOP (WatchdogSec=2s), active "
          f"again {t_back:.1f} s after it (RestartSec=2); plant watchdog stopped the wheels "
          f"{wd if wd is None else round(wd, 3)} s after SIGSTOP")
    assert 1.0 <= t_kill <= 3.0, t_kill
    assert wd is not None and wd < 0.3 and wd < t_kill, (wd, t_kill)
    assert again["MainPID"] not in ("0", first["MainPID"])
    assert "Fatal Python error: Aborted" in out, out[-2000:]
