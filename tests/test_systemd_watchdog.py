"""The shipped units under a real systemd manager: `virgort@` stays `activating`
(STATUS "waiting for its plant") until a plant is up, then `active`; frozen mid-motion
(SIGSTOP) it is killed by systemd's watchdog (Result=watchdog, faulthandler's stacks in
its log) and restarted (NRestarts=1, a new MainPID, active again), and the plant's own
200 ms watchdog has stopped the wheels long before the kill. The bridge unit likewise
waits for its serial port, and is killed and restarted when frozen.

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

from tests.helpers import RELAX, ROOT, Procs, Watch, hub_endpoint, ready, wait

pytestmark = [pytest.mark.systemd, pytest.mark.zenoh, pytest.mark.slow]

ROBOT = "wd1"
# Mounts of /proc/sys, /sys/fs/cgroup, kernel logs, /home, a private /proc: refused
# (226/NAMESPACE) or hiding the notify socket in the container this was written in.
CONTAINER_CANNOT = ("ProtectHome", "ProtectKernelTunables", "ProtectKernelLogs",
                    "ProtectControlGroups", "ProtectProc", "ProcSubset")


def _systemctl(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["systemctl", "--user", *args], capture_output=True, text=True,
                          timeout=30)


def _show(unit: str, *props: str) -> dict[str, str]:
    out = _systemctl("show", unit, *(f"-p{p}" for p in props)).stdout
    return dict(line.split("=", 1) for line in out.splitlines() if "=" in line)


def _manager() -> bool:
    if shutil.which("systemctl") is None or not os.environ.get("XDG_RUNTIME_DIR"):
        return False
    try:
        return _systemctl("show", "-pVersion").returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


class Installed:
    """A shipped unit installed as a runtime unit of the user manager, with ExecStart,
    WorkingDirectory and logs (a file) made for this checkout."""

    def __init__(self, tmp_path: Path) -> None:
        if not _manager():
            pytest.skip("no systemd user manager (see hil/user_systemd.sh)")
        self.dir = Path(os.environ["XDG_RUNTIME_DIR"]) / "systemd" / "user"
        self.dir.mkdir(parents=True, exist_ok=True)
        self.log = tmp_path / "unit.log"
        self.units: list[tuple[str, str]] = []  # (template file, instance)

    def install(self, shipped: str, template: str, instance: str, argv: list[str],
                extra: str = "") -> str:
        text = (ROOT / "config" / "systemd" / shipped).read_text()
        for key in (*CONTAINER_CANNOT, "User", "Group", "ReadOnlyPaths", "EnvironmentFile"):
            text = re.sub(rf"(?m)^{key}=.*$", "", text)
        text = re.sub(r"(?m)^ExecStart=.*$", "ExecStart=" + shlex.join(argv), text)
        text = re.sub(r"(?m)^WorkingDirectory=.*$", f"WorkingDirectory={ROOT}", text)
        text = text.replace("[Service]\n", f"[Service]\nStandardOutput=append:{self.log}\n"
                            f"StandardError=append:{self.log}\n{extra}", 1)
        (self.dir / template).write_text(text)
        unit = template.replace("@", f"@{instance}")
        self.units.append((template, unit))
        assert _systemctl("daemon-reload").returncode == 0
        assert _systemctl("start", "--no-block", unit).returncode == 0
        return unit

    def close(self) -> None:
        for template, unit in self.units:
            _systemctl("stop", unit)
            _systemctl("reset-failed", unit)
            (self.dir / template).unlink(missing_ok=True)
        _systemctl("daemon-reload")


@pytest.fixture
def installed(tmp_path: Path):
    i = Installed(tmp_path)
    try:
        yield i
    finally:
        i.close()


def _frozen_then_restarted(unit: str) -> tuple[float, float, dict[str, str], dict[str, str]]:
    """SIGSTOP the unit's main process; (seconds until systemd's watchdog result, until
    it is active again with one restart, the MainPID before, after)."""
    first = _show(unit, "MainPID", "NRestarts")
    assert first["NRestarts"] == "0"
    t0 = time.monotonic()
    os.kill(int(first["MainPID"]), signal.SIGSTOP)
    results: list[dict[str, str]] = []
    assert wait(lambda: results.append(_show(unit, "Result", "SubState")) or
                results[-1]["Result"] == "watchdog", 10, step=0.05), results[-3:]
    t_kill = time.monotonic() - t0
    assert wait(lambda: _show(unit, "ActiveState")["ActiveState"] == "active"
                and _show(unit, "NRestarts")["NRestarts"] == "1", 30), _show(
        unit, "ActiveState", "SubState", "StatusText", "NRestarts")
    return t_kill, time.monotonic() - t0, first, _show(unit, "MainPID")


def test_a_frozen_runtime_is_killed_by_the_watchdog_and_restarted(installed):
    p = Procs(ROBOT, sim=False, run=False)
    try:
        unit = installed.install(
            "virgort.service", "virgort@.service", ROBOT,
            [sys.executable, "-m", "virgort", "run", "--robot", "%i", *RELAX, *p.common,
             "--log-level", "info"])
        # No plant: activating, saying what it waits for.
        assert wait(lambda: "waiting for its plant" in _show(unit, "StatusText")[
            "StatusText"], 20), _show(unit, "ActiveState", "StatusText")
        time.sleep(1.0)
        assert _show(unit, "ActiveState")["ActiveState"] == "activating"
        p.start_sim()
        assert wait(lambda: _show(unit, "ActiveState")["ActiveState"] == "active", 20), _show(
            unit, "ActiveState", "SubState", "StatusText")
        with p.session() as s:
            w = Watch(s, ROBOT)
            ready(p)
            assert p.cmd("goto", "0.6", "0.0").returncode == 0
            assert wait(w.moving, 10), "robot never moved"
            t0 = time.monotonic()
            t_kill, t_back, first, again = _frozen_then_restarted(unit)
            wd = w.watchdog_stop_after(t0)
    finally:
        p.close()
    out = installed.log.read_text()
    print(f"\nsystemd: watchdog kill {t_kill:.2f} s after SIGSTOP (WatchdogSec=2s), active "
          f"again {t_back:.1f} s after it (RestartSec=2); plant watchdog stopped the wheels "
          f"{wd if wd is None else round(wd, 3)} s after SIGSTOP")
    assert 1.0 <= t_kill <= 3.0, t_kill
    assert wd is not None and wd < 0.3 and wd < t_kill, (wd, t_kill)
    assert again["MainPID"] not in ("0", first["MainPID"])
    assert "Fatal Python error: Aborted" in out, out[-2000:]


@pytest.mark.hil
def test_the_bridge_unit_waits_for_its_port_and_is_restarted_when_frozen(installed):
    """The shipped bridge unit on the mock firmware's pty (reached through a link made
    only later, in XDG_RUNTIME_DIR: the unit's /tmp is private): activating while the
    port is missing, active once it opens; frozen, killed by the watchdog and back."""
    fw = subprocess.Popen([sys.executable, "-m", "hil.mock_firmware"], cwd=ROOT,
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    link = Path(os.environ["XDG_RUNTIME_DIR"]) / "virgort-test-tty"
    link.unlink(missing_ok=True)
    try:
        assert fw.stdout is not None
        pty = os.path.realpath(fw.stdout.readline().strip())  # /dev/pts/N
        unit = installed.install(
            "virgort-bridge.service", "virgort-bridge@.service", "wdb1",
            [sys.executable, "-m", "virgort", "bridge", "--robot", "%i", "--serial",
             str(link), "--listen", hub_endpoint(), "--no-multicast-scouting", "--set",
             "zenoh.connect=[]"], extra="DeviceAllow=char-pts rw\n")
        assert wait(lambda: "waiting for serial" in _show(unit, "StatusText")["StatusText"],
                    20), _show(unit, "ActiveState", "StatusText")
        time.sleep(1.0)
        assert _show(unit, "ActiveState")["ActiveState"] == "activating"
        link.symlink_to(pty)
        assert wait(lambda: _show(unit, "ActiveState")["ActiveState"] == "active", 20)
        assert _show(unit, "StatusText")["StatusText"] == f"serial {link} open"
        t_kill, t_back, first, again = _frozen_then_restarted(unit)
    finally:
        link.unlink(missing_ok=True)
        fw.send_signal(signal.SIGINT)
        fw.communicate(timeout=5)
    print(f"\nbridge: watchdog kill {t_kill:.2f} s after SIGSTOP, active again {t_back:.1f} s")
    assert 1.0 <= t_kill <= 3.0, t_kill
    assert again["MainPID"] not in ("0", first["MainPID"])
