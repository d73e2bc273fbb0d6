"""Mock firmware ↔ pty ↔ `virgort bridge` ↔ Zenoh (loopback, no scouting) ↔ ZenohPlant."""

from __future__ import annotations

import asyncio
import json
import signal
import subprocess
import time

import pytest

from tests.helpers import hub_endpoint, plant_link, start_bridge, until
from virgort.messages import WheelCommand

pytestmark = [pytest.mark.hil, pytest.mark.zenoh]


class FwEvents:
    """The firmware's JSON events as it writes them (it flushes each line), so a test
    can wait for one instead of sleeping."""

    def __init__(self, fw: subprocess.Popen):
        import threading

        self.events: list[dict] = []
        self.rest: list[str] = []
        self._thread = threading.Thread(target=self._read, args=(fw,), daemon=True)
        self._thread.start()

    def _read(self, fw: subprocess.Popen) -> None:
        assert fw.stderr is not None
        for line in fw.stderr:
            if line.startswith("{"):
                self.events.append(json.loads(line))
            else:
                self.rest.append(line)

    async def wait_for(self, event: str, after: float, timeout: float = 5.0) -> bool:
        return await until(lambda: any(e["event"] == event and e["t"] > after
                                        for e in list(self.events)), timeout)

    def finish(self, timeout: float = 5.0) -> list[dict]:
        self._thread.join(timeout)
        return list(self.events)


def test_chain_drives_with_faults_and_stops_when_the_bridge_dies():
    """With 1 % corrupted and 1 % dropped frames the robot drives on command, the errors
    are counted, and after SIGKILL of the bridge the firmware watchdog stops the wheels
    within 200 ms of the bridge's last frame."""
    hub = hub_endpoint()
    fw, br = start_bridge(["--corrupt-rate", "0.01", "--drop-rate", "0.01"], hub, "hil1")
    fw_events = FwEvents(fw)
    try:
        async def main():
            async with plant_link(hub, "hil1") as (plant, ports):
                assert await until(lambda: ports.pose.peek() is not None, 10.0)
                x0 = ports.pose.peek().value.x
                t0 = time.monotonic()
                n = 0
                while time.monotonic() - t0 < 2.0:
                    n += 1
                    plant.command_wheels(WheelCommand(time.monotonic(), n, 0.04, 0.04, "test"))
                    await asyncio.sleep(0.02)
                moved = ports.pose.peek().value.x - x0
                mags = ports.mag.peek().seq
                status = ports.status.peek().value
                br.kill()
                t_kill = time.monotonic()
                await fw_events.wait_for("watchdog_trip", t_kill)
                return moved, mags, status, t_kill

        moved, mags, status, t_kill = asyncio.run(main())
    finally:
        br.kill()
        fw.send_signal(signal.SIGINT)
        fw.wait(timeout=5)
        events = fw_events.finish()
        br.communicate(timeout=5)
    trips = [e for e in events if e["event"] == "watchdog_trip" and e["t"] > t_kill]
    assert moved > 0.04  # ~0.08 m at 0.04 m/s for 2 s, minus start-up
    assert mags > 100
    c = status.counters
    assert c["crc_errors"] + c["framing_errors"] > 0 and c["lost_frames"] > 0
    assert c["wheels_rejected"] == 0 and c["fw_crc_errors"] == 0
    assert trips, "the watchdog never tripped after the bridge died"
    stop_after_kill = trips[0]["t"] - t_kill
    # On the firmware's own clock: 200 ms after the last frame it got, within a loop step.
    assert 0.2 <= trips[0]["since_last_cmd_s"] <= 0.21
    # Across processes only loosely (a loaded 2-core machine): the last frame was recent.
    assert stop_after_kill <= 1.0
    print(f"moved {moved:.3f} m; counters {c}; watchdog {stop_after_kill * 1000:.0f} ms "
          f"after SIGKILL, {trips[0]['since_last_cmd_s'] * 1000:.0f} ms after the last frame")


def test_sigint_sends_zero_and_exits_0():
    """SIGINT makes the bridge send zero wheels and exit 0 (no watchdog trip needed)."""
    hub = hub_endpoint()
    fw, br = start_bridge(["--log-targets"], hub, "hil2")
    fw_events = FwEvents(fw)
    try:
        async def main():
            async with plant_link(hub, "hil2") as (plant, ports):
                assert await until(lambda: ports.pose.peek() is not None, 10.0)
                for n in range(10):
                    plant.command_wheels(WheelCommand(time.monotonic(), n, 0.04, 0.04, "t"))
                    await asyncio.sleep(0.02)
                t_sig = time.monotonic()
                br.send_signal(signal.SIGINT)
                rc = await asyncio.to_thread(br.wait, 5)
                await fw_events.wait_for("watchdog_trip", t_sig)
                return rc

        rc = asyncio.run(main())
    finally:
        br.kill()
        fw.send_signal(signal.SIGINT)
        fw.wait(timeout=5)
        events = fw_events.finish()
    assert rc == 0
    trips = [e for e in events if e["event"] == "watchdog_trip"]
    stops = [e for e in events if e["event"] == "wheels_stopped"]
    targets = [e for e in events if e["event"] == "target"]
    assert trips and stops and targets
    # The bridge's zero: the firmware was told (0, 0) after driving, before its watchdog
    # tripped (a watchdog stop would log its zero target at the trip's own time) ...
    moving = [i for i, e in enumerate(targets) if e["left"] > 0.03]
    assert moving, targets
    zero = next(e for e in targets[moving[-1]:] if (e["left"], e["right"]) == (0.0, 0.0))
    assert zero["t"] < trips[0]["t"], (zero, trips[0])
    # ... so the wheels were already at rest when it tripped (same firmware step).
    assert stops[0]["since_last_cmd_s"] == trips[0]["since_last_cmd_s"]
