"""Plain value types that cross task, process and wire boundaries.

Everything is SI (m, s, rad, T). `t` is the source's clock in seconds (the runtime's
injected clock in-process; the publisher's monotonic clock over Zenoh), `seq` a
per-stream sequence number. These types depend on nothing else in virgort.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True, slots=True)
class MagSample:
    """One magnetometer reading in the robot body frame (x forward, y left, z up), tesla,
    with the IMU yaw measured at the same instant (world frame, rad, CCW from +x)."""

    t: float
    seq: int
    bx: float
    by: float
    bz: float
    yaw: float
    yaw_rate: float = 0.0


@dataclass(frozen=True, slots=True)
class Pose:
    """Robot pose in the world frame: position (m), heading (rad), speeds."""

    t: float
    seq: int
    x: float
    y: float
    yaw: float
    v: float = 0.0  # forward speed, m/s
    omega: float = 0.0  # yaw rate, rad/s


@dataclass(frozen=True, slots=True)
class WheelCommand:
    """Target wheel surface speeds (m/s). `t` is when it was decided."""

    t: float
    seq: int
    left: float
    right: float
    reason: str = ""  # e.g. "track", "brake", "stop", "stale:sensor"

    @property
    def is_stop(self) -> bool:
        return self.left == 0.0 and self.right == 0.0


@dataclass(frozen=True, slots=True)
class Detection:
    """The detector's verdict for one magnetometer sample."""

    t: float
    seq: int
    flagged: bool
    alpha: float  # approach angle in the body frame, rad, CCW from forward
    magnitude: float  # |ΔB|, T
    distance: float | None  # estimated distance sensor → obstacle, m (None if unknown)


@dataclass(frozen=True, slots=True)
class PlantStatus:
    """What the plant (sim, bridge) reports of itself."""

    t: float
    seq: int
    tumbled: bool = False
    contact: bool = False
    watchdog_stopped: bool = False
    faults: tuple[str, ...] = ()
    counters: dict[str, int] = field(default_factory=dict)
