"""One robot's record in the simulated world: its true state, what it was told, and what
happened to it (tumble, contacts, watchdog trips, trace). `SimWorld` owns and steps these;
the ball's own physics is `virgort.sim.ball`, contacts are `virgort.sim.contacts`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["SimRobot", "TumbleEvent"]


@dataclass(frozen=True, slots=True)
class TumbleEvent:
    """When the ball fell over (world time, s), its speed then (m/s) and deceleration (m/s²)."""

    t: float
    speed_mps: float
    decel_mps2: float


@dataclass
class SimRobot:
    """One ball in the world. Fields are the true state; samples add noise.

    The underscore fields are the sim's own bookkeeping, written by `SimWorld` and
    `virgort.sim.contacts` only: a lower bound on the clearance and the steps since the
    last exact contact check, and whether a status is owed before the next beat."""

    robot_id: str
    index: int
    x: float
    y: float
    yaw: float
    parked: bool = False
    target_left: float = 0.0
    target_right: float = 0.0
    left: float = 0.0  # actual wheel surface speeds, m/s
    right: float = 0.0
    v: float = 0.0
    omega: float = 0.0
    cmd_t: float = -math.inf
    commands: int = 0
    watchdog_stopped: bool = False
    watchdog_trips: int = 0
    tumble: TumbleEvent | None = None
    contact: bool = False
    contacts: int = 0
    min_clearance_m: float = math.inf
    path_length_m: float = 0.0
    trace: list[tuple[float, float, float, float, float]] = field(default_factory=list)
    mag_seq: int = 0
    pose_seq: int = 0
    status_seq: int = 0
    # Lower bound on the clearance, so exact checks run only near something.
    _free_m: float = -1.0
    _unchecked: int = 0
    _status_dirty: bool = True

    @property
    def tumbled(self) -> bool:
        return self.tumble is not None
