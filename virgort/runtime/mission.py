"""The mission: the waypoint list, where the robot is along it, and how it ended.

`MissionState` is the record; `apply` (a new mission from a command) and `advance`
(the commander task's step) are its pure steps. The runtime holds the record: a
command replaces it at once, on the loop, and the commander task advances it.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from virgort.control.avoidance import Mode
from virgort.messages import Pose
from virgort.runtime import journal as jr


class MissionOutcome(enum.StrEnum):
    """Where a mission stands (a `str`, so the wire and `== "active"` keep working)."""

    IDLE = "idle"  # no mission, or an empty one
    ACTIVE = "active"
    REACHED = "reached"  # the final waypoint reached
    FAILED = "failed"  # the ball tumbled


@dataclass(frozen=True, slots=True)
class Goal:
    """What the commander asks the controller to reach."""

    x: float
    y: float
    index: int
    final: bool
    mission: int


@dataclass(frozen=True, slots=True)
class MissionState:
    """The waypoints (m, world frame), the mission's id, the current waypoint's index."""

    points: tuple[tuple[float, float], ...] = ()
    id: int = 0
    index: int = 0
    outcome: MissionOutcome = MissionOutcome.IDLE

    @property
    def final_index(self) -> int:
        return len(self.points) - 1

    def goal(self) -> Goal | None:
        """The waypoint to steer for while the mission is active."""
        if self.outcome is not MissionOutcome.ACTIVE:
            return None
        x, y = self.points[self.index]
        return Goal(x, y, self.index, self.index == self.final_index, self.id)


def apply(state: MissionState, points: tuple[tuple[float, float], ...]) -> MissionState:
    """A new mission replaces the old one, with the next id (empty: none, idle)."""
    outcome = MissionOutcome.ACTIVE if points else MissionOutcome.IDLE
    return MissionState(points, state.id + 1, 0, outcome)


def advance(
    state: MissionState, t: float, pose: Pose | None, mode: Mode, tumbled: bool,
    zone: float,
) -> tuple[MissionState, tuple[jr.Event, ...]]:
    """One commander cycle. A tumble fails an active mission. The protocol in DONE at
    the final waypoint reaches it; tracking within `zone` (m) of an earlier one moves
    on to the next (never during a stop-turn-go: its detour may pass a waypoint)."""
    if state.outcome is not MissionOutcome.ACTIVE:
        return state, ()
    if tumbled:
        return (MissionState(state.points, state.id, state.index, MissionOutcome.FAILED),
                (jr.MissionFailed(t, state.id, "tumbled"),))
    if mode is Mode.DONE and state.index == state.final_index:
        return (MissionState(state.points, state.id, state.index, MissionOutcome.REACHED),
                (jr.MissionReached(t, state.id, state.index),))
    if pose is not None and state.index < state.final_index and mode is Mode.TRACKING:
        x, y = state.points[state.index]
        if math.hypot(pose.x - x, pose.y - y) <= zone:
            return (MissionState(state.points, state.id, state.index + 1, state.outcome),
                    (jr.WaypointReached(t, state.id, state.index),))
    return state, ()
