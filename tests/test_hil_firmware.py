"""The mock firmware: its 200 ms watchdog (in virtual time and through a real pty),
its telemetry, its reset behaviour, and baud-rate throttling."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
import time

import pytest

from hil.firmware_core import FirmwareCore
from hil.robot_model import make_robot
from virgort.config import VirgoConfig
from virgort.serial.link import SerialLink
from virgort.serial.protocol import Boot, FrameDecoder, FrameEncoder, Odom, Wheels

pytestmark = pytest.mark.hil


def _core(cfg=None):
    cfg, robot = make_robot(cfg or VirgoConfig(), None, seed=1)
    return FirmwareCore(cfg, robot, now=0.0), robot


def test_watchdog_stops_wheels_200ms_after_last_command():
    """In virtual time, the wheel target drops to zero once 200 ms pass without a command,
    and not before."""
    core, robot = _core()
    enc = FrameEncoder()
    dt = 0.001
    t = 0.0
    while t < 0.5:  # commands at 20 Hz for half a second
        if abs(t / 0.05 - round(t / 0.05)) < 1e-9:
            core.receive(enc.encode(Wheels(0.05, 0.05)), t)
        core.tick(t)
        robot.step(dt)
        t = round(t + dt, 6)
    last_cmd = core.last_cmd
    trip_at = None
    while t < 1.5:
        core.tick(t)
        robot.step(dt)
        if trip_at is None and robot.cmd == (0.0, 0.0):
            trip_at = t
        t = round(t + dt, 6)
    assert trip_at is not None
    delay = trip_at - last_cmd
    assert 0.2 <= delay <= 0.2 + 2 * dt
    stopped = [e for e in core.events if e.name == "wheels_stopped"]
    assert stopped and robot.wheel_speeds() == (0.0, 0.0)


def test_reset_restarts_sequence_and_odometry_where_the_robot_stands():
    """After a reset the first frame is BOOT with seq 0, and odometry starts at zero."""
    core, robot = _core()
    core.receive(FrameEncoder().encode(Wheels(0.05, 0.05)), 0.0)
    for i in range(1, 200):
        robot.step(0.005)
        core.tick(i * 0.005)
    assert robot.r.x > 0.005  # 0.05 m/s until the watchdog stops it, 200 ms on
    core.reset(1.0)
    frames = FrameDecoder().feed(b"".join(core.tick(1.0)))
    assert isinstance(frames[0].msg, Boot) and frames[0].seq == 0
    odom = next(f.msg for f in frames if isinstance(f.msg, Odom))
    assert abs(odom.x) < 1e-6 and abs(odom.y) < 1e-6
    assert robot.cmd == (0.0, 0.0)


def test_mock_firmware_keeps_to_the_baud_rate_and_its_watchdog():
    """Through a real pty the firmware fills but never exceeds a too-slow line (dropping
    whole frames), and its watchdog stops the wheels ~200 ms after the last command."""
    baud = 48000
    proc = subprocess.Popen(
        [sys.executable, "-m", "hil.mock_firmware", "--baud", str(baud)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        path = proc.stdout.readline().strip()
        counts: dict[str, int] = {}

        def on_frame(f):
            counts[type(f.msg).__name__] = counts.get(type(f.msg).__name__, 0) + 1

        async def main():
            link = SerialLink(path, on_frame=on_frame)
            task = asyncio.create_task(link.run())
            assert await link.wait_connected(3.0)
            t0 = time.monotonic()
            while time.monotonic() - t0 < 1.0:
                link.send(Wheels(0.04, 0.04))
                await asyncio.sleep(0.05)
            c0, b0 = dict(counts), link.counters()["bytes_rx"]
            await asyncio.sleep(1.0)
            rate = link.counters()["bytes_rx"] - b0
            mags = counts.get("Mag", 0) - c0.get("Mag", 0)
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)
            return rate, mags, link.counters()

        byte_rate, mag_rate, counters = asyncio.run(main())
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=5)
    events = [json.loads(line) for line in err.splitlines() if line.startswith("{")]
    trips = [e for e in events if e["event"] == "watchdog_trip"]
    assert proc.returncode == 0
    assert byte_rate <= baud / 10 * 1.05
    # Telemetry needs ~6.3 kB/s: at 57600 baud (5.76 kB/s) the line is full and the
    # firmware drops frames, which the host sees as sequence gaps, never as bad frames.
    assert byte_rate >= baud / 10 * 0.8
    assert counters["lost_frames"] > 0 and counters["crc_errors"] == 0
    assert 40 <= mag_rate <= 100  # 80 Hz nominal, thinned by the full line
    assert trips and 0.2 <= trips[0]["since_last_cmd_s"] <= 0.23
    print(f"firmware → host {byte_rate} B/s at {baud} baud; mag {mag_rate}/s; "
          f"lost {counters['lost_frames']}; watchdog trip "
          f"{trips[0]['since_last_cmd_s'] * 1000:.1f} ms after the last command")
