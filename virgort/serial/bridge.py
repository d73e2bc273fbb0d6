"""`virgort bridge`: the real robot on Zenoh, under the same keys as `virgort sim`.

Firmware frames become MagSample (MAG + the IMU heading), Pose (odometry, re-anchored
after a firmware reset) and PlantStatus (flags + link counters); WheelCommands from
Zenoh become WHEELS frames, repeated only while Zenoh keeps sending, else zero.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections import deque
from typing import Protocol

from virgort.config import VirgoConfig
from virgort.messages import MagSample, PlantStatus, Pose, WheelCommand
from virgort.serial.link import SerialLink
from virgort.serial.protocol import (
    Boot,
    Frame,
    Heartbeat,
    Imu,
    Mag,
    Odom,
    ResetCause,
    Status,
    StatusFlags,
    Wheels,
)

log = logging.getLogger(__name__)

ZERO = Wheels(0.0, 0.0)
# Frames of different types are stamped apart by a few ms and may arrive out of order by
# one frame; an uptime that falls by more than this is a restart.
UPTIME_SLACK_S = 0.5
# Undecodable input (CRC, framing, version/length/type errors) faster than this over the
# last second is a fault, `serial_framing`: noise, a wrong baud rate, or not our firmware.
# A healthy line has none; a bad cable a few per second, still worth only the counters.
FRAME_ERROR_FAULT_PER_S = 20.0
FRAME_ERROR_WINDOW_S = 1.0


class PlantSink(Protocol):
    """The Zenoh side (`virgort.transport.plant_server.PlantServer` has this shape)."""

    def publish_mag(self, m: MagSample) -> None: ...
    def publish_pose(self, p: Pose) -> None: ...
    def publish_status(self, s: PlantStatus) -> None: ...


def compose(anchor: tuple[float, float, float], x: float, y: float, yaw: float):
    """World pose of an odometry pose whose origin sits at `anchor` (x, y, yaw)."""
    ax, ay, ayaw = anchor
    c, s = math.cos(ayaw), math.sin(ayaw)
    w = ayaw + yaw
    return ax + c * x - s * y, ay + s * x + c * y, math.atan2(math.sin(w), math.cos(w))


def valid_command(cmd: WheelCommand, vmax: float) -> bool:
    """A command worth forwarding: finite and within what the motors can do."""
    limit = vmax * 1.05  # slack for rounding upstream; anything beyond is a bug
    return all(math.isfinite(v) and abs(v) <= limit for v in (cmd.left, cmd.right))


class SerialBridge:
    """Serial frames ↔ plant messages. Runs on one event loop; `on_wheels` must be
    called on that loop (PlantServer.on_wheels(..., loop=loop) does so)."""

    def __init__(self, cfg: VirgoConfig, link: SerialLink, sink: PlantSink,
                 clock=time.monotonic):
        self.cfg = cfg
        self.link = link
        self.sink = sink
        self.now = clock
        self._cmd: Wheels = ZERO
        self._cmd_at: float | None = None
        self._imu: Imu | None = None
        self._fw_status: Status | None = None
        self._anchor = (0.0, 0.0, 0.0)
        self._last_world: tuple[float, float, float] | None = None
        self._boots_seen = 0
        self._uptime: float | None = None  # the firmware's last reported uptime, s
        self._seq = {"mag": 0, "pose": 0, "status": 0}
        self.counters = {
            "wheels_forwarded": 0, "wheels_rejected": 0, "firmware_resets": 0,
            "mag_published": 0, "pose_published": 0, "boots_missed": 0,
        }
        self.stopping = False
        # (time, cumulative frame errors) at each status, for the error rate's window.
        self._errors: deque[tuple[float, int]] = deque([(self.now(), 0)])
        link.on_frame = self.on_frame

    # -- Zenoh → robot ------------------------------------------------------

    def on_wheels(self, cmd: WheelCommand) -> None:
        if self.stopping:
            return
        if not valid_command(cmd, self.cfg.robot.max_wheel_speed_mps):
            self.counters["wheels_rejected"] += 1
            log.warning("rejected wheel command %r", cmd)
            return
        self._cmd = Wheels(cmd.left, cmd.right)
        self._cmd_at = self.now()
        self.counters["wheels_forwarded"] += 1
        self.link.send(self._cmd)  # at once: the periodic resend only keeps it alive

    def current_wheels(self) -> Wheels:
        """What to send now: the last command while Zenoh keeps it fresh, else zero."""
        timeout = self.cfg.serial.command_timeout_s
        if self._cmd_at is None or self.now() - self._cmd_at > timeout:
            return ZERO
        return self._cmd

    async def feed_loop(self) -> None:
        """Resend the wheel target and a heartbeat at heartbeat_hz, well inside the
        firmware watchdog, so the robot moves only while commands keep arriving."""
        period = 1.0 / self.cfg.serial.heartbeat_hz
        t0 = self.now()
        while True:
            if self.link.connected:
                self.link.send(ZERO if self.stopping else self.current_wheels())
                self.link.send(Heartbeat(self.now() - t0))
            await asyncio.sleep(period)

    async def stop_wheels(self, repeats: int = 3) -> None:
        """Shutdown: send zero a few times (one may be lost) and let it leave the port."""
        self.stopping = True
        self._cmd, self._cmd_at = ZERO, None
        for _ in range(repeats):
            self.link.send(ZERO)
            await asyncio.sleep(0.01)
        await self.link.flush()

    # -- robot → Zenoh ------------------------------------------------------

    def _next(self, stream: str) -> int:
        self._seq[stream] += 1
        return self._seq[stream]

    def _restarted(self, msg: object) -> bool:
        """True when the firmware's uptime ran backwards: it restarted and its BOOT frame
        was lost on the line (1 frame in 100 on a noisy link), so re-anchor all the same."""
        up = getattr(msg, "t", None)
        if up is None:
            up = getattr(msg, "uptime", None)
        if up is None:
            return False
        last, self._uptime = self._uptime, up
        return last is not None and up < last - UPTIME_SLACK_S

    def on_frame(self, frame: Frame) -> None:
        msg = frame.msg
        t = self.now()
        if not isinstance(msg, Boot) and self._restarted(msg):
            self.counters["boots_missed"] += 1
            log.warning("firmware uptime went back to %.3f s without a BOOT frame: "
                        "treating it as a reset", self._uptime)
            self._reanchor()
        if isinstance(msg, Imu):
            self._imu = msg
        elif isinstance(msg, Mag):
            yaw, rate = 0.0, 0.0
            if self._imu is not None:
                # The two sensors sample apart; carry the heading to the mag instant.
                dt = max(-0.1, min(0.1, msg.t - self._imu.t))
                yaw = self._imu.yaw + self._imu.wz * dt
                rate = self._imu.wz
            self.sink.publish_mag(
                MagSample(t, self._next("mag"), msg.bx, msg.by, msg.bz, yaw, rate))
            self.counters["mag_published"] += 1
        elif isinstance(msg, Odom):
            x, y, yaw = compose(self._anchor, msg.x, msg.y, msg.yaw)
            self._last_world = (x, y, yaw)
            self.sink.publish_pose(Pose(t, self._next("pose"), x, y, yaw, msg.v, msg.omega))
            self.counters["pose_published"] += 1
        elif isinstance(msg, Status):
            self._fw_status = msg
        elif isinstance(msg, Boot):
            self._on_boot(msg)

    def _reanchor(self) -> None:
        if self._last_world is not None:
            # Odometry restarted at zero where the robot stands: keep the world frame.
            self._anchor = self._last_world
            self.counters["firmware_resets"] += 1

    def _on_boot(self, msg: Boot) -> None:
        self._boots_seen += 1
        self._uptime = None  # the next frames count up from zero again
        self._reanchor()
        try:
            cause = ResetCause(msg.reset_cause).name
        except ValueError:
            cause = str(msg.reset_cause)
        log.warning("firmware started (reset cause %s, fw %d.%d)", cause, msg.fw_major,
                    msg.fw_minor)

    def frame_error_rate(self, now: float, errors: int) -> float:
        """Frame errors per second over the last `FRAME_ERROR_WINDOW_S` (at least): the
        baseline is the newest sample at least a window old."""
        hist = self._errors
        hist.append((now, errors))
        while len(hist) > 2 and hist[1][0] <= now - FRAME_ERROR_WINDOW_S:
            hist.popleft()
        t0, e0 = hist[0]
        return (errors - e0) / max(FRAME_ERROR_WINDOW_S, now - t0)

    def plant_status(self) -> PlantStatus:
        counters = dict(self.link.counters())
        counters.update(self.counters)
        faults: list[str] = []
        fw = self._fw_status
        if not self.link.connected:
            faults.append("serial_down")
        errors = sum(counters.get(k, 0)
                     for k in ("crc_errors", "framing_errors", "other_frame_errors"))
        if self.frame_error_rate(self.now(), errors) > FRAME_ERROR_FAULT_PER_S:
            faults.append("serial_framing")
        flags = StatusFlags(fw.flags) if fw is not None else StatusFlags.NONE
        if fw is not None:
            counters.update({
                "fw_watchdog_trips": fw.watchdog_trips, "fw_crc_errors": fw.crc_errors,
                "fw_framing_errors": fw.framing_errors, "fw_lost_frames": fw.lost_frames,
                "fw_frames_rx": fw.frames_rx, "fw_tx_dropped": fw.tx_dropped,
            })
            for f in (StatusFlags.IMU_FAULT, StatusFlags.MAG_FAULT, StatusFlags.MOTOR_FAULT,
                      StatusFlags.LOW_BATTERY, StatusFlags.TX_OVERFLOW):
                if flags & f:
                    faults.append(str(f.name).lower())
        return PlantStatus(
            t=self.now(), seq=self._next("status"),
            tumbled=bool(flags & StatusFlags.TUMBLED),
            contact=bool(flags & StatusFlags.CONTACT),
            watchdog_stopped=bool(flags & StatusFlags.WATCHDOG_STOPPED),
            faults=tuple(faults), counters=counters,
        )

    async def status_loop(self) -> None:
        period = 1.0 / self.cfg.serial.bridge_status_hz
        while True:
            self.sink.publish_status(self.plant_status())
            await asyncio.sleep(period)

    async def run(self) -> None:
        """Link, feeder and status under one TaskGroup until cancelled. Call
        `stop_wheels()` before cancelling so the robot is left stopped."""
        async with asyncio.TaskGroup() as tg:
            tg.create_task(self.link.run(), name="serial-link")
            tg.create_task(self.feed_loop(), name="wheel-feeder")
            tg.create_task(self.status_loop(), name="bridge-status")
