"""The mock firmware's logic, as the STM32 would run it, with time passed in.

It decodes host frames, keeps the 200 ms wheel watchdog, steps the robot model and
says which telemetry frames are due. No clock and no I/O here, so tests drive it at
any speed; `hil.mock_firmware` adds the pseudo-terminal, the baud rate and the faults.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

from virgort.config import VirgoConfig
from virgort.serial.protocol import (
    Boot,
    FrameDecoder,
    FrameEncoder,
    Heartbeat,
    Imu,
    Mag,
    Message,
    Odom,
    ResetCause,
    Status,
    StatusFlags,
    Wheels,
)

FW_VERSION = (0, 3)
HEARTBEAT_HZ = 5.0


class RobotModel(Protocol):
    """What the firmware sees of the robot: motors in, sensors out (SI, world truth)."""

    def set_wheels(self, left: float, right: float) -> None: ...
    def step(self, dt: float) -> None: ...
    def mag_body(self) -> tuple[float, float, float]: ...
    def imu(self) -> tuple[float, float, float, float]: ...  # yaw, wx, wy, wz
    def pose(self) -> tuple[float, float, float, float, float]: ...  # x, y, yaw, v, ω
    def wheel_speeds(self) -> tuple[float, float]: ...
    @property
    def tumbled(self) -> bool: ...
    @property
    def contact(self) -> bool: ...


def wrap_angle(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


@dataclass
class Event:
    """Something the firmware log reports (watchdog trips, stops, resets), times in s."""

    name: str
    t: float
    data: dict[str, float] = field(default_factory=dict)


class _Schedule:
    """A fixed-rate emitter on the firmware clock."""

    def __init__(self, hz: float, start: float) -> None:
        self.period = 1.0 / hz
        self.next = start

    def due(self, now: float) -> bool:
        if now < self.next:
            return False
        # Skip missed slots rather than bursting after a stall.
        self.next = max(self.next + self.period, now)
        return True


class FirmwareCore:
    """The firmware, minus its UART and timers."""

    def __init__(self, cfg: VirgoConfig, robot: RobotModel, now: float) -> None:
        self.cfg = cfg
        self.robot = robot
        self.events: list[Event] = []
        self.boots = 0
        self._boot(now, ResetCause.POWER_ON, origin=(0.0, 0.0, 0.0))

    # -- boot / reset -------------------------------------------------------

    def _boot(self, now: float, cause: ResetCause, origin: tuple[float, float, float]) -> None:
        sc = self.cfg.serial
        self.boots += 1
        self.boot_time = now
        self.reset_cause = cause
        self.decoder = FrameDecoder()
        self.encoder = FrameEncoder()
        self.origin = origin
        self.target = (0.0, 0.0)
        self.last_cmd: float | None = None
        self.fed = False
        self.watchdog_trips = 0
        self.tripped_at: float | None = None
        self.tx_dropped = 0
        self.robot.set_wheels(0.0, 0.0)
        self._boot_sent = False
        self._mag = _Schedule(self.cfg.sim.mag_hz, now)
        self._odom = _Schedule(sc.odom_hz, now)
        self._status = _Schedule(sc.status_hz, now)
        self._hb = _Schedule(HEARTBEAT_HZ, now)
        self.events.append(Event("boot", now, {"cause": float(cause)}))

    def reset(self, now: float, cause: ResetCause = ResetCause.SOFTWARE) -> None:
        """An MCU reset: wheels stop, counters and sequence restart, and odometry restarts
        at zero where the robot now stands (the robot itself does not move)."""
        x, y, yaw, _, _ = self.robot.pose()
        self._boot(now, cause, origin=(x, y, yaw))

    def uptime(self, now: float) -> float:
        return now - self.boot_time

    # -- receive ------------------------------------------------------------

    def receive(self, data: bytes, now: float) -> None:
        for frame in self.decoder.feed(data):
            msg = frame.msg
            if isinstance(msg, Wheels):
                self._command(msg, now)

    def _command(self, msg: Wheels, now: float) -> None:
        vmax = self.cfg.robot.max_wheel_speed_mps
        # The motor driver saturates; the host should never ask for more.
        left = max(-vmax, min(vmax, msg.left))
        right = max(-vmax, min(vmax, msg.right))
        self.target = (left, right)
        self.last_cmd = now
        if not self.fed:
            self.fed = True
            self.tripped_at = None
        self.robot.set_wheels(left, right)

    # -- periodic -----------------------------------------------------------

    @property
    def watchdog_stopped(self) -> bool:
        return not self.fed

    def check_watchdog(self, now: float) -> None:
        limit = self.cfg.serial.watchdog_s
        if self.fed and self.last_cmd is not None and now - self.last_cmd > limit:
            self.fed = False
            self.watchdog_trips += 1
            self.tripped_at = now
            self.target = (0.0, 0.0)
            self.robot.set_wheels(0.0, 0.0)
            self.events.append(
                Event("watchdog_trip", now, {"since_last_cmd_s": now - self.last_cmd})
            )
        if self.tripped_at is not None and self.last_cmd is not None:
            left, right = self.robot.wheel_speeds()
            if left == 0.0 and right == 0.0:
                self.events.append(
                    Event("wheels_stopped", now, {"since_last_cmd_s": now - self.last_cmd})
                )
                self.tripped_at = None

    def telemetry(self, now: float) -> list[Message]:
        """The messages due now, in sending order."""
        out: list[Message] = []
        up = self.uptime(now)
        if not self._boot_sent:
            self._boot_sent = True
            out.append(Boot(int(self.reset_cause), *FW_VERSION))
        if self._mag.due(now):
            yaw, wx, wy, wz = self.robot.imu()
            out.append(Imu(up, wrap_angle(yaw), wx, wy, wz))
            out.append(Mag(up, *self.robot.mag_body()))
        if self._odom.due(now):
            out.append(self._odometry(up))
        if self._status.due(now):
            out.append(self.status(up))
        if self._hb.due(now):
            out.append(Heartbeat(up))
        return out

    def _odometry(self, up: float) -> Odom:
        x, y, yaw, v, omega = self.robot.pose()
        ox, oy, oyaw = self.origin
        c, s = math.cos(oyaw), math.sin(oyaw)
        dx, dy = x - ox, y - oy
        return Odom(up, c * dx + s * dy, -s * dx + c * dy, wrap_angle(yaw - oyaw), v, omega)

    def status(self, up: float) -> Status:
        flags = StatusFlags.NONE
        if self.watchdog_stopped:
            flags |= StatusFlags.WATCHDOG_STOPPED
        if self.robot.tumbled:
            flags |= StatusFlags.TUMBLED
        if self.robot.contact:
            flags |= StatusFlags.CONTACT
        s = self.decoder.stats
        return Status(
            up, int(flags), int(self.reset_cause), self.watchdog_trips,
            s.crc_errors, s.framing_errors, s.lost_frames, s.frames, self.tx_dropped,
        )

    def tick(self, now: float) -> list[bytes]:
        """Watchdog, then the encoded frames due now."""
        self.check_watchdog(now)
        return [self.encoder.encode(m) for m in self.telemetry(now)]
