"""The client's own result types: how a mission ended, and the events the runtime's
journal has no record for. Plain frozen values with no dependency on the runtime, so that
`import virgort.client` stays light.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True, slots=True)
class PlantLink:
    """The runtime's view of its plant's liveliness changed (the daemon publishes it).

    Attributes
    ----------
    t : float
        When it was published, s (the runtime's clock).
    alive : bool
        Whether the plant is there now.
    reason : str or None
        Why it is gone.
    """

    t: float
    alive: bool
    reason: str | None


@dataclass(frozen=True, slots=True)
class UnknownEvent:
    """An event of a type this client does not know (a newer runtime): kept whole.

    Attributes
    ----------
    t : float
        Its time, s (the runtime's clock; the publisher's if it has none).
    type : str
        Its `type`.
    data : Mapping
        Every field as published.
    """

    t: float
    type: str
    data: Mapping[str, Any]


class Ending(enum.StrEnum):
    """How a mission ended, for `Robot.wait` (``reached`` and ``failed`` are the runtime's
    `MissionOutcome` values)."""

    REACHED = "reached"
    FAILED = "failed"
    CANCELLED = "cancelled"  # a newer mission replaced it before its end was seen


@dataclass(frozen=True, slots=True)
class MissionResult:
    """The end of one mission.

    Attributes
    ----------
    mission : int
        Its id.
    ending : Ending
        Reached, failed, or cancelled (replaced by mission `by`).
    reason : str or None
        Why it failed (e.g. ``"tumbled"``).
    by : int or None
        The mission that replaced a cancelled one.
    """

    mission: int
    ending: Ending
    reason: str | None = None
    by: int | None = None

    @property
    def reached(self) -> bool:
        """Whether the final waypoint was reached."""
        return self.ending is Ending.REACHED
