"""`MissionOutcome`, where a mission stands: the runtime's mission record holds it and
its status reply carries it, which `virgort cmd wait-idle` reads. Its own module, below
everything like `units`, so that the operator's commands import it without the runtime
(nor `dataclasses`, which `messages` needs)."""

from __future__ import annotations

import enum


class MissionOutcome(enum.StrEnum):
    """Where a mission stands (a `str`, so the wire and `== "active"` keep working)."""

    IDLE = "idle"  # no mission, or an empty one
    ACTIVE = "active"
    REACHED = "reached"  # the final waypoint reached
    FAILED = "failed"  # the ball tumbled
