"""SerialBridge without a port: pose re-anchoring after firmware resets (with and without
the BOOT frame), the wheel command timeout, command validation and status counters."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from virgort.config import VirgoConfig
from virgort.messages import WheelCommand
from virgort.serial.bridge import SerialBridge, compose
from virgort.serial.protocol import (
    Boot,
    Frame,
    Heartbeat,
    Odom,
    ResetCause,
    Status,
    StatusFlags,
    Wheels,
)


class FakeLink:
    def __init__(self):
        self.sent: list = []
        self.connected = True
        self.on_frame = None

    def send(self, msg) -> bool:
        self.sent.append(msg)
        return True

    def counters(self) -> dict[str, int]:
        return {"frames_rx": 7, "crc_errors": 2}


class Sink:
    def __init__(self):
        self.mag, self.pose, self.status = [], [], []

    def publish_mag(self, m):
        self.mag.append(m)

    def publish_pose(self, p):
        self.pose.append(p)

    def publish_status(self, s):
        self.status.append(s)


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _bridge():
    link, sink, clock = FakeLink(), Sink(), Clock()
    return SerialBridge(VirgoConfig(), link, sink, clock=clock), link, sink, clock


def _odom(up, x, y=0.0, yaw=0.0):
    return Frame(0, Odom(up, x, y, yaw, 0.0, 0.0))


@pytest.mark.parametrize(("anchor", "local", "world"), [
    ((0.0, 0.0, 0.0), (0.1, 0.2, 0.3), (0.1, 0.2, 0.3)),
    ((1.0, 2.0, 0.0), (0.1, 0.0, 0.0), (1.1, 2.0, 0.0)),
    ((1.0, 0.0, math.pi / 2), (0.1, 0.0, 0.0), (1.0, 0.1, math.pi / 2)),
    ((0.0, 0.0, math.pi), (0.0, 0.1, math.pi / 2), (0.0, -0.1, -math.pi / 2)),
])
def test_compose_table(anchor, local, world):
    """An odometry pose is placed in the world frame by its anchor (table)."""
    got = compose(anchor, *local)
    assert got == pytest.approx(world, abs=1e-12)


@given(st.floats(-1, 1), st.floats(-1, 1), st.floats(-math.pi, math.pi),
       st.floats(-1, 1), st.floats(-1, 1), st.floats(-math.pi, math.pi))
def test_compose_keeps_distances(ax, ay, ayaw, x, y, yaw):
    """Composition is a rigid motion: the distance from the anchor is the local range."""
    wx, wy, _ = compose((ax, ay, ayaw), x, y, yaw)
    assert math.hypot(wx - ax, wy - ay) == pytest.approx(math.hypot(x, y), abs=1e-9)


def test_pose_continues_across_a_reset_with_boot():
    """After a BOOT, odometry restarting at zero continues from the last world pose."""
    b, _, sink, _ = _bridge()
    b.on_frame(Frame(0, Boot(int(ResetCause.POWER_ON), 0, 3)))
    b.on_frame(_odom(5.0, 0.30, 0.02, 0.5))
    b.on_frame(Frame(0, Boot(int(ResetCause.SOFTWARE), 0, 3)))
    b.on_frame(_odom(0.02, 0.0))
    b.on_frame(_odom(0.04, 0.01))
    last = sink.pose[-1]
    assert (last.x, last.y) == pytest.approx(
        (0.30 + 0.01 * math.cos(0.5), 0.02 + 0.01 * math.sin(0.5)))
    assert last.yaw == pytest.approx(0.5)
    assert b.counters["firmware_resets"] == 1 and b.counters["boots_missed"] == 0


def test_pose_continues_when_the_boot_frame_was_lost():
    """A restart seen only as the firmware uptime running backwards re-anchors too."""
    b, _, sink, _ = _bridge()
    b.on_frame(_odom(5.0, 0.30))
    b.on_frame(Frame(0, Heartbeat(5.01)))
    b.on_frame(_odom(0.03, 0.0))
    b.on_frame(_odom(0.05, 0.02))
    assert sink.pose[-1].x == pytest.approx(0.32)
    assert b.counters["boots_missed"] == 1 and b.counters["firmware_resets"] == 1


def test_out_of_order_stamps_are_not_a_restart():
    """Frames stamped a few ms apart and arriving out of order do not re-anchor."""
    b, _, sink, _ = _bridge()
    b.on_frame(_odom(5.000, 0.30))
    b.on_frame(_odom(4.990, 0.29))
    assert b.counters["boots_missed"] == 0
    assert sink.pose[-1].x == pytest.approx(0.29)


def test_wheel_command_times_out_to_zero():
    """The bridge repeats a Zenoh command only while it is younger than the timeout."""
    b, link, _, clock = _bridge()
    b.on_wheels(WheelCommand(0.0, 1, 0.03, 0.04, "track"))
    assert link.sent[-1] == Wheels(0.03, 0.04)
    clock.t += 0.19
    assert b.current_wheels() == Wheels(0.03, 0.04)
    clock.t += 0.02
    assert b.current_wheels() == Wheels(0.0, 0.0)


@pytest.mark.parametrize("left", [math.nan, math.inf, 1.0, -0.2])
def test_bad_wheel_commands_are_rejected(left):
    """Non-finite or impossible wheel speeds are counted and never forwarded."""
    b, link, _, _ = _bridge()
    b.on_wheels(WheelCommand(0.0, 1, left, 0.0, "track"))
    assert link.sent == [] and b.counters["wheels_rejected"] == 1


def test_status_carries_flags_and_both_sides_counters():
    """PlantStatus maps the firmware's flags and carries link, bridge and firmware counters."""
    b, link, _, _ = _bridge()
    flags = StatusFlags.CONTACT | StatusFlags.WATCHDOG_STOPPED | StatusFlags.LOW_BATTERY
    b.on_frame(Frame(0, Status(1.0, int(flags), 0, 3, 4, 5, 6, 700, 8)))
    s = b.plant_status()
    assert s.contact and s.watchdog_stopped and not s.tumbled
    assert s.faults == ("low_battery",)
    assert s.counters["crc_errors"] == 2 and s.counters["fw_crc_errors"] == 4
    assert s.counters["fw_watchdog_trips"] == 3 and s.counters["fw_frames_rx"] == 700
    link.connected = False
    assert "serial_down" in b.plant_status().faults
