"""The one interface through which the runtime sees a robot.

An in-process simulation, the Zenoh adapter (to `virgort sim` or `virgort bridge`) and
anything else that can move wheels and report a magnetometer and a pose implement
`Plant`. The runtime hands the plant a `PlantPorts` to fill and calls
`command_wheels` from its tasks; it never knows which plant it has.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from virgort.messages import MagSample, PlantStatus, Pose, WheelCommand
from virgort.runtime.channels import Latest
from virgort.runtime.clock import Clock
from virgort.runtime.neighbours import Neighbours


@dataclass
class PlantPorts:
    """Where a plant delivers what it measures. Stamps are the runtime clock's time of
    arrival (so ages are comparable across processes and machines)."""

    mag: Latest[MagSample]
    pose: Latest[Pose]
    status: Latest[PlantStatus]
    neighbours: Neighbours  # the other robots' latest poses (plants that know them)

    @classmethod
    def create(cls, clock: Clock) -> PlantPorts:
        return cls(Latest("mag", clock), Latest("pose", clock), Latest("plant_status", clock),
                   Neighbours(clock))


class Plant(Protocol):
    """A robot the runtime can drive."""

    async def run(self, ports: PlantPorts) -> None:
        """Deliver samples into `ports` until cancelled. May raise TransportError."""
        ...

    def command_wheels(self, cmd: WheelCommand) -> None:
        """Hand a wheel command to the robot now. Must not block; latest wins."""
        ...

    def link_ok(self) -> bool:
        """False when the plant knows its link to the robot is down."""
        ...

    def conflicts(self) -> tuple[str, ...]:
        """What makes it unsafe to drive through this plant now, by name: e.g.
        `runtime` (another runtime drives this robot id), `plant` (two plants answer for
        it). Empty when all is well. The runtime holds the robot while any is present."""
        ...
