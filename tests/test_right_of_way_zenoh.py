"""Right of way over Zenoh: two `virgort run` processes driving two robots of one
`virgort sim` on loopback; each runtime follows the other's pose keys, and at a crossing
the one with the other on its right names the duty in its status, waits, and neither
touches the other."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from tests.helpers import RELAX, Procs, ready
from virgort.transport import client

pytestmark = [pytest.mark.zenoh, pytest.mark.slow]

CROSSING = """
name = "crossing"
[[robots]]
id = "r1"
x_m = -0.25
y_m = 0.0
heading_deg = 0.0
waypoints = [{ x_m = 0.3, y_m = 0.0 }]
[[robots]]
id = "r2"
x_m = 0.0
y_m = -0.25
heading_deg = 90.0
waypoints = [{ x_m = 0.0, y_m = 0.3 }]
[sim]
seed = 2
mag_noise_ut = 3.0
"""


def _crossing(tmp_path: Path, *extra: str) -> dict[str, object]:
    """Drive both robots through the crossing at 3 cm/s; what r1's status showed."""
    path = tmp_path / "crossing.toml"
    path.write_text(CROSSING)
    speed = ["--set", "controller.cruise_speed_mps=0.03", *extra]
    p = Procs("r1", sim_args=["--scenario", str(path)], run_args=speed)
    try:
        p.start("run2", ["run", "--robot", "r2", *RELAX, *speed])
        ready(p, "r1")
        ready(p, "r2")
        duties: set[str] = set()
        contact = False
        with p.session() as s:
            m1 = client.data_or_raise(client.call(s, "r1", "goto", {"x_m": 0.3, "y_m": 0.0}))
            m2 = client.data_or_raise(client.call(s, "r2", "goto", {"x_m": 0.0, "y_m": 0.3}))
            assert m1["mission"] >= 1 and m2["mission"] >= 1
            deadline = time.monotonic() + 60
            states: dict[str, str] = {}
            while time.monotonic() < deadline:
                for rid in ("r1", "r2"):
                    st = client.data_or_raise(client.call(s, rid, "status", timeout_s=3.0))
                    states[rid] = st["mission"]["state"]
                    contact |= bool(st["plant"] and st["plant"]["contact"])
                    if rid == "r1" and st["right_of_way"]:
                        duties.add(st["right_of_way"])
                if all(v != "active" for v in states.values()):
                    break
                time.sleep(0.05)
        return {"duties": duties, "contact": contact, "states": states}
    finally:
        p.close()


def test_at_a_crossing_over_zenoh_the_robot_with_the_other_on_its_right_waits(
        tmp_path: Path) -> None:
    got = _crossing(tmp_path)
    assert "give_way:r2" in got["duties"], got
    assert got["states"] == {"r1": "reached", "r2": "reached"}, got
    assert not got["contact"], got
