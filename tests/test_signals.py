"""A18: SIGHUP (a closed terminal or ssh session) and the other catchable terminating
signals end `virgort run`, `virgort sim` and `virgort bridge` as SIGINT does: wheels
commanded to zero, exit 0. Real processes on loopback (the bridge on a real pty)."""

from __future__ import annotations

import asyncio
import signal
import time

import pytest

from tests.helpers import (
    Procs,
    Watch,
    firmware_events,
    hub_endpoint,
    plant_link,
    start_bridge,
    start_mission,
    until,
    wait,
)
from virgort.messages import WheelCommand

pytestmark = [pytest.mark.zenoh, pytest.mark.slow]


@pytest.mark.parametrize("sig", [signal.SIGHUP, signal.SIGQUIT])
def test_run_mid_motion_signal_stops_wheels_and_exits_0(sig):
    p = Procs()
    try:
        with p.session() as s:
            w = Watch(s, "r1")
            start_mission(p, w)
            t0 = time.monotonic()
            p.procs["run"].send_signal(sig)
            rc = p.procs["run"].wait(10)
            assert wait(lambda: w.stopped_after(t0) is not None, 3)
            last = w.wheels[-1][1]
    finally:
        p.close()
    assert rc == 0, f"{sig.name}: exit {rc}"
    assert last.left == 0.0 and last.right == 0.0, last


def test_sim_sighup_exits_0_with_summary():
    p = Procs()
    try:
        with p.session() as s:
            w = Watch(s, "r1")
            assert wait(lambda: bool(w.poses), 15), "sim never published"
        p.procs["sim"].send_signal(signal.SIGHUP)
        _, err = p.procs["sim"].communicate(timeout=10)
        rc = p.procs["sim"].returncode
    finally:
        p.close()
    assert rc == 0, err
    assert "virgort sim: {" in err, err


@pytest.mark.hil
def test_bridge_sighup_sends_zero_and_exits_0():
    hub = hub_endpoint()
    fw, br = start_bridge([], hub, "hil3")
    try:
        async def main() -> int:
            async with plant_link(hub, "hil3") as (plant, ports):
                assert await until(lambda: ports.pose.peek() is not None, 10.0)
                for n in range(10):
                    plant.command_wheels(WheelCommand(time.monotonic(), n, 0.04, 0.04, "t"))
                    await asyncio.sleep(0.02)
                br.send_signal(signal.SIGHUP)
                rc = await asyncio.to_thread(br.wait, 5)
                await asyncio.sleep(0.4)
                return rc

        rc = asyncio.run(main())
    finally:
        br.kill()
        fw.send_signal(signal.SIGINT)
        _, err = fw.communicate(timeout=5)
    assert rc == 0
    # The bridge's zero reached the firmware before its silence tripped the watchdog.
    stops = [e for e in firmware_events(err) if e["event"] == "wheels_stopped"]
    assert stops and stops[0]["since_last_cmd_s"] <= 0.21, stops
