"""The shipped systemd units: valid (`systemd-analyze verify`), hardened
(`systemd-analyze security --offline=yes` at most 2.0, "OK"), supervised (Type=notify,
WatchdogSec=), stopped by SIGTERM and never by SIGHUP; the bridge keeps its devices."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from tests.helpers import ROOT

UNITS = {"virgort@.service": "virgort.service",
         "virgort-bridge@.service": "virgort-bridge.service"}
MAX_EXPOSURE = 2.0

analyze = shutil.which("systemd-analyze")
needs_analyze = pytest.mark.skipif(analyze is None, reason="systemd-analyze not installed")


def _service(name: str) -> dict[str, list[str]]:
    """[Service] keys → every value given (systemd allows repeats)."""
    out: dict[str, list[str]] = {}
    section = None
    for line in (ROOT / "config" / "systemd" / name).read_text().splitlines():
        line = line.strip()
        if line.startswith("["):
            section = line
        elif section == "[Service]" and "=" in line and not line.startswith("#"):
            k, v = line.split("=", 1)
            out.setdefault(k, []).append(v)
    return out


def _copy(tmp_path: Path, installed: str, shipped: str) -> Path:
    """The unit as installed, with ExecStart=/bin/true (the venv does not exist here)."""
    text = (ROOT / "config" / "systemd" / shipped).read_text()
    unit = tmp_path / installed
    unit.write_text(re.sub(r"(?m)^ExecStart=.*$", "ExecStart=/bin/true", text))
    return unit


@pytest.mark.parametrize("shipped", UNITS.values())
def test_units_stop_by_sigterm_and_never_by_sighup(shipped):
    """KillSignal=SIGTERM, SendSIGHUP=no, no ExecReload (reload must not signal)."""
    s = _service(shipped)
    assert s["KillSignal"] == ["SIGTERM"] and s["SendSIGHUP"] == ["no"]
    assert "ExecReload" not in s


@pytest.mark.parametrize("shipped", UNITS.values())
def test_units_are_supervised_by_the_notify_protocol(shipped):
    """Type=notify (READY once the plant link / serial port is up) with only the main
    process allowed to notify, a watchdog well above the plant's 200 ms one (the wheels
    stop before systemd acts) and a restart on failure, which includes a watchdog kill."""
    s = _service(shipped)
    assert s["Type"] == ["notify"] and s["NotifyAccess"] == ["main"]
    (watchdog,) = s["WatchdogSec"]
    assert watchdog.endswith("s") and 1.0 <= float(watchdog[:-1]) <= 5.0, watchdog
    assert s["Restart"] == ["on-failure"]
    assert "AF_UNIX" in s["RestrictAddressFamilies"][0].split()  # the notify socket


def test_only_the_runtime_loses_its_devices():
    """The runtime gets PrivateDevices=; the bridge needs its serial port instead."""
    assert _service("virgort.service")["PrivateDevices"] == ["true"]
    bridge = _service("virgort-bridge.service")
    assert "PrivateDevices" not in bridge and bridge["DevicePolicy"] == ["closed"]
    assert "char-ttyACM rw" in bridge["DeviceAllow"]


@needs_analyze
@pytest.mark.parametrize(("installed", "shipped"), UNITS.items())
def test_units_verify_and_rate_ok(tmp_path, installed, shipped):
    """`systemd-analyze verify` is silent; the offline security rating is ≤ 2.0."""
    unit = _copy(tmp_path, installed, shipped)
    v = subprocess.run([analyze, "verify", str(unit)], capture_output=True, text=True,
                       timeout=60)
    assert v.returncode == 0 and v.stderr.strip() == "", v.stderr
    s = subprocess.run([analyze, "security", "--offline=yes", str(unit)],
                       capture_output=True, text=True, timeout=60)
    m = re.search(r"Overall exposure level for \S+: (\d+\.\d+)", s.stdout + s.stderr)
    assert m, s.stdout[-2000:] + s.stderr[-2000:]
    print(f"{installed}: exposure {m.group(1)}")
    assert float(m.group(1)) <= MAX_EXPOSURE
