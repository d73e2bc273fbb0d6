"""The mock firmware: its 200 ms watchdog (in virtual time and through a real pty),
its telemetry, its reset behaviour, baud-rate throttling, corrupt host frames, and the
SimWorld robot it drives (scenario files, obstacles, contacts)."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hil.firmware_core import FirmwareCore
from hil.mock_firmware import RxLine
from hil.robot_model import make_robot
from virgort.config import VirgoConfig
from virgort.errors import ScenarioError
from virgort.serial.link import SerialLink
from virgort.serial.protocol import Boot, FrameDecoder, FrameEncoder, Odom, StatusFlags, Wheels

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
            c0, b0, w0 = dict(counts), link.counters()["bytes_rx"], time.monotonic()
            await asyncio.sleep(1.0)  # a measuring window (rates over the time it took)
            took = time.monotonic() - w0
            rate = (link.counters()["bytes_rx"] - b0) / took
            mags = (counts.get("Mag", 0) - c0.get("Mag", 0)) / took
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
    # (Loosely from below: a firmware process starved of CPU on a loaded 2-core machine
    # under-fills the line; the claim is the ceiling.)
    assert byte_rate >= baud / 10 * 0.5
    assert counters["lost_frames"] > 0 and counters["crc_errors"] == 0
    assert 20 <= mag_rate <= 100  # 80 Hz nominal, thinned by the full line
    assert trips and 0.2 <= trips[0]["since_last_cmd_s"] <= 0.23
    print(f"firmware → host {byte_rate:.0f} B/s at {baud} baud; mag {mag_rate:.0f}/s; "
          f"lost {counters['lost_frames']}; watchdog trip "
          f"{trips[0]['since_last_cmd_s'] * 1000:.1f} ms after the last command")


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 10_000), st.integers(0, 7),
       st.floats(-0.06, 0.06), st.floats(-0.06, 0.06))
def test_a_corrupt_command_is_counted_and_never_acted_on(pos, bit, left, right):
    """Any one-bit error in a WHEELS frame is caught (CRC or framing error, counted) and
    leaves the wheel target as it was."""
    core, robot = _core()
    enc = FrameEncoder()
    core.receive(enc.encode(Wheels(0.01, 0.02)), 0.0)
    before = core.target
    frame = bytearray(enc.encode(Wheels(left, right)))
    i = pos % (len(frame) - 1)  # never the delimiter: that would only shorten the frame
    frame[i] ^= 1 << bit
    core.receive(bytes(frame), 0.01)
    s = core.decoder.stats
    assert core.target == before and robot.cmd == before
    assert s.crc_errors + s.framing_errors + s.length_errors + s.type_errors >= 1
    # The next good frame is taken again: the decoder resynchronised on the delimiter.
    core.receive(enc.encode(Wheels(0.03, 0.03)), 0.02)
    assert core.target == (0.03, 0.03)


def test_rx_line_corrupts_and_drops_whole_host_frames():
    """The receive-side fault injector damages about the asked share of frames, one bit
    each, and everything it damages is rejected by the firmware's decoder."""
    rx = RxLine(np.random.default_rng(3), corrupt=0.2, drop=0.1)
    enc = FrameEncoder()
    dec = FrameDecoder()
    n = 2000
    wire = b"".join(enc.encode(Wheels(0.04, -0.04)) for _ in range(n))
    out = b"".join(rx.feed(wire[i:i + 7]) for i in range(0, len(wire), 7))  # odd chunks
    good = dec.feed(out)
    st_ = rx.stats
    assert st_["frames"] == n
    assert 0.07 * n < st_["dropped"] < 0.13 * n
    assert 0.15 * n < st_["corrupted"] < 0.25 * n
    assert len(good) == n - st_["dropped"] - st_["corrupted"]
    assert all(f.msg == Wheels(0.04, -0.04) for f in good)
    assert dec.stats.crc_errors + dec.stats.framing_errors >= st_["corrupted"]


def test_scenario_world_has_its_obstacles_and_start(tmp_path):
    """--scenario reads the real scenario format: start pose, obstacles and [set] values
    reach the firmware's world, and the obstacle shows in the magnetometer."""
    f = tmp_path / "s.toml"
    f.write_text(
        '[robot]\nx_m = 0.329\ny_m = -0.05\nheading_deg = 0.0\n'
        '[[waypoints]]\nx_m = 0.8\ny_m = 0.0\n'
        '[[obstacles]]\nkind = "box"\nx_m = 0.4\ny_m = -0.05\nsize_m = 0.08\n'
        '[sim]\nmag_noise_ut = 0.0\n[set]\n"serial.odom_hz" = 25.0\n')
    cfg, robot = make_robot(VirgoConfig(), f)
    assert cfg.serial.odom_hz == 25.0
    assert robot.pose()[:3] == pytest.approx((0.329, -0.05, 0.0))
    assert len(robot.world.obstacles) == 1
    _, far = make_robot(VirgoConfig(), None)
    near_b = np.array(robot.mag_body())
    far_b = np.array(far.mag_body())
    # 3.1 cm from the cube's face (just clear of the shell, which a scenario requires)
    # the distortion is well over 100 µT, the noise ~3 µT.
    assert np.linalg.norm(near_b - far_b) > 100e-6


def test_contact_with_an_obstacle_reaches_the_status_flags(tmp_path):
    """Driving into a scenario's cube sets CONTACT in the firmware status and counts it."""
    f = tmp_path / "s.toml"
    f.write_text('[robot]\nx_m = 0.30\n[[waypoints]]\nx_m = 0.8\ny_m = 0.0\n'
                 '[[obstacles]]\nkind = "box"\nx_m = 0.4\ny_m = 0.0\n')
    cfg, robot = make_robot(VirgoConfig(), f)
    core = FirmwareCore(cfg, robot, now=0.0)
    enc = FrameEncoder()
    t = 0.0
    while t < 2.0:  # 0.03 m of gap at 0.03 m/s
        core.receive(enc.encode(Wheels(0.03, 0.03)), t)
        core.tick(t)
        robot.step(0.05)
        t += 0.05
    assert robot.contact and robot.contacts == 1
    assert core.status(t).has(StatusFlags.CONTACT)
    assert robot.pose()[0] == pytest.approx(0.4 - 0.04 - cfg.robot.shell_radius_m, abs=1e-3)


def test_scenario_errors_name_the_field(tmp_path):
    """A bad scenario file is a ScenarioError naming the dotted field."""
    f = tmp_path / "bad.toml"
    f.write_text('[[waypoints]]\nx_m = 0.8\ny_m = 0.0\n'
                 '[[obstacles]]\nkind = "box"\nx_m = 0.4\ny_m = 0.0\nsize_m = -1\n')
    with pytest.raises(ScenarioError, match=r"obstacles\.0\.size_m"):
        make_robot(VirgoConfig(), f)
