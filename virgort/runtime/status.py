"""The runtime's status as a typed record; `as_dict()` is its wire form (runtime/status,
the `status` command's reply), with units named in the keys (degrees only here)."""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from virgort.control.avoidance import Mode
from virgort.messages import PlantStatus, Pose
from virgort.runtime.mission import Goal, MissionOutcome, MissionState
from virgort.runtime.safety import HoldKind


class HeldMode(enum.StrEnum):
    """The status `mode` while a hold wins over the protocol's mode."""

    ESTOPPED = "estopped"
    SAFE_STOP = "safe_stop"
    PAUSED = "paused"


# The holds that `status()` shows as its mode (the others do not change it).
HELD_MODE = {HoldKind.ESTOP: HeldMode.ESTOPPED, HoldKind.SAFE_STOP: HeldMode.SAFE_STOP,
             HoldKind.PAUSED: HeldMode.PAUSED}

@dataclass(frozen=True, slots=True)
class MissionStatus:
    state: MissionOutcome
    id: int
    index: int
    waypoints: int
    goal: tuple[float, float] | None

    @classmethod
    def of(cls, m: MissionState, goal: Goal | None) -> MissionStatus:
        """`goal`: the one on the commander's channel (None: no goal, or none yet)."""
        return cls(m.outcome, m.id, m.index, len(m.points),
                   None if goal is None else (goal.x, goal.y))

    def as_dict(self) -> dict[str, Any]:
        return {"state": self.state.value, "id": self.id, "index": self.index,
                "waypoints": self.waypoints,
                "goal": None if self.goal is None else list(self.goal)}


@dataclass(frozen=True, slots=True)
class RuntimeStatus:
    """What the robot is doing: `mode` is a hold, else the protocol's mode (which is
    kept through the hold: it carries on from there once the hold is lifted)."""

    robot: str
    t: float
    running: bool
    mode: HeldMode | Mode
    avoid_mode: Mode
    hold: str | None
    mission: MissionStatus
    paused: bool
    estop: bool
    safe_stop: str | None
    stale: tuple[str, ...]
    conflicts: tuple[str, ...]
    pose: Pose | None
    pose_age: float
    wheels: tuple[float, float]  # m/s, left and right, as last commanded
    obstacle_flag: bool
    avoidance_events: int
    link_ok: bool
    plant: PlantStatus | None
    tasks: Mapping[str, Any]
    channels: Mapping[str, Any]
    right_of_way: str | None = None  # the duty toward a neighbour: `give_way:r2`, …

    def as_dict(self) -> dict[str, Any]:
        pose, plant = self.pose, self.plant
        return {
            "robot": self.robot, "t": self.t, "running": self.running,
            "mode": self.mode.value, "avoid_mode": self.avoid_mode.value, "hold": self.hold,
            "mission": self.mission.as_dict(),
            "paused": self.paused, "estop": self.estop, "safe_stop": self.safe_stop,
            "stale": list(self.stale), "conflicts": list(self.conflicts),
            "pose": None if pose is None else {
                "x_m": pose.x, "y_m": pose.y, "yaw_deg": math.degrees(pose.yaw),
                "v_mps": pose.v, "age_s": self.pose_age,
            },
            "wheels": {"left_mps": self.wheels[0], "right_mps": self.wheels[1]},
            "obstacle_flag": self.obstacle_flag,
            "avoidance_events": self.avoidance_events,
            "link_ok": self.link_ok,
            "plant": None if plant is None else {
                "tumbled": plant.tumbled, "contact": plant.contact,
                "watchdog_stopped": plant.watchdog_stopped,
                "faults": list(plant.faults), "counters": dict(plant.counters),
            },
            "tasks": dict(self.tasks),
            "channels": dict(self.channels),
            "right_of_way": self.right_of_way,
        }
