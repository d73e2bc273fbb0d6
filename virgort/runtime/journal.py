"""The runtime's journal: typed events and records in SI, bounded logs, listeners.

The tasks hand it frozen records; units are converted (degrees, µT, cm, rounding) only
in `as_dict()`, at the edge where the logs, the event stream and the scenario report
read them. The journal is the one writer of its logs.
"""

from __future__ import annotations

import enum
import logging
import math
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields, replace
from typing import Any, ClassVar

from virgort.control.avoidance import Transition
from virgort.messages import Detection, Pose

log = logging.getLogger("virgort.runtime")

# The `type` listeners see for a `DetectionRecord` (published among the events; it is
# logged apart from them, so it is no `EventType`).
DETECTION = "detection"
EVENT_LOG = 512
# Bounded: a daemon runs for days (a scenario's handful all fit).
RECORD_LOG = 1000


class EventType(enum.StrEnum):
    """The `type` of an event on the runtime's event stream."""

    STOP = "stop"
    RESUME = "resume"
    ESTOP = "estop"
    RESET = "reset"
    CONFIG = "config"
    TRANSITION = "transition"
    MISSION = "mission"
    MISSION_FAILED = "mission_failed"
    MISSION_REACHED = "mission_reached"
    WAYPOINT_REACHED = "waypoint_reached"
    SAFE_STOP = "safe_stop"
    RECOVERED = "recovered"
    RIGHT_OF_WAY = "right_of_way"


class _Event:
    """An event: `t` (s, the runtime's clock) and the fields its `kind` names, in wire
    order. `as_dict()` is the wire form: `t_s` rounded to 0.1 ms, then `type`."""

    __slots__ = ()
    kind: ClassVar[EventType]
    t: float

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"t_s": round(self.t, 4), "type": self.kind.value}
        for f in fields(self):  # type: ignore[arg-type]
            if f.name != "t":
                out[f.name] = getattr(self, f.name)
        return out


@dataclass(frozen=True, slots=True)
class Stopped(_Event):
    kind: ClassVar[EventType] = EventType.STOP
    t: float
    reason: str = "command"


@dataclass(frozen=True, slots=True)
class Resumed(_Event):
    kind: ClassVar[EventType] = EventType.RESUME
    t: float


@dataclass(frozen=True, slots=True)
class Estopped(_Event):
    kind: ClassVar[EventType] = EventType.ESTOP
    t: float


@dataclass(frozen=True, slots=True)
class Reset(_Event):
    """A reset, with what it found latched (`safe_stop` is the stop's name)."""

    kind: ClassVar[EventType] = EventType.RESET
    t: float
    estop: bool
    safe_stop: str | None


@dataclass(frozen=True, slots=True)
class ConfigChanged(_Event):
    kind: ClassVar[EventType] = EventType.CONFIG
    t: float
    changes: Mapping[str, Any]


@dataclass(frozen=True, slots=True)
class MissionStarted(_Event):
    kind: ClassVar[EventType] = EventType.MISSION
    t: float
    id: int
    waypoints: int


@dataclass(frozen=True, slots=True)
class MissionFailed(_Event):
    kind: ClassVar[EventType] = EventType.MISSION_FAILED
    t: float
    mission: int  # the id of the mission that ended (a waiter tells its own from these)
    reason: str


@dataclass(frozen=True, slots=True)
class MissionReached(_Event):
    kind: ClassVar[EventType] = EventType.MISSION_REACHED
    t: float
    mission: int
    index: int


@dataclass(frozen=True, slots=True)
class WaypointReached(_Event):
    kind: ClassVar[EventType] = EventType.WAYPOINT_REACHED
    t: float
    mission: int
    index: int


@dataclass(frozen=True, slots=True)
class SafeStopped(_Event):
    """A safe stop began or changed its cause (`was`: the cause before, if any)."""

    kind: ClassVar[EventType] = EventType.SAFE_STOP
    t: float
    reason: str
    was: str | None


@dataclass(frozen=True, slots=True)
class Recovered(_Event):
    kind: ClassVar[EventType] = EventType.RECOVERED
    t: float
    after: str


@dataclass(frozen=True, slots=True)
class RightOfWay(_Event):
    """The robot's duty toward a neighbour changed (`give_way:r2`, `keep_right:r3`;
    None: it stands on), with the duty before."""

    kind: ClassVar[EventType] = EventType.RIGHT_OF_WAY
    t: float
    duty: str | None
    was: str | None


@dataclass(frozen=True, slots=True)
class TransitionEvent(_Event):
    """A change of the protocol's mode (`avoidance.Transition`), stamped when logged."""

    kind: ClassVar[EventType] = EventType.TRANSITION
    t: float
    transition: Transition

    def as_dict(self) -> dict[str, Any]:
        ev = self.transition
        return {
            "t_s": round(self.t, 4), "type": self.kind.value,
            "from": ev.from_mode.value, "to": ev.to_mode.value,
            "reason": ev.reason, "alpha_deg": ev.alpha_deg, "turn": ev.turn,
            "speed_at_detection_mps": ev.speed_at_detection_mps, "braked": ev.braked,
            "intermediate": ev.intermediate,
        }


Event = (Stopped | Resumed | Estopped | Reset | ConfigChanged | MissionStarted
         | MissionFailed | MissionReached | WaypointReached | SafeStopped | Recovered
         | RightOfWay | TransitionEvent)


@dataclass(frozen=True, slots=True)
class DetectionRecord:
    """A rising obstacle flag (or a re-arm under one), SI; `x`, `y` the pose then."""

    t: float
    alpha: float  # rad
    magnitude: float  # T
    distance: float | None  # m
    x: float | None
    y: float | None

    @classmethod
    def of(cls, t: float, det: Detection, pose: Pose | None) -> DetectionRecord:
        return cls(t, det.alpha, det.magnitude, det.distance,
                   None if pose is None else pose.x, None if pose is None else pose.y)

    def as_dict(self) -> dict[str, Any]:
        return {
            "t_s": round(self.t, 4), "alpha_deg": round(math.degrees(self.alpha), 2),
            "magnitude_ut": round(self.magnitude * 1e6, 2),
            "distance_cm": None if self.distance is None else round(self.distance * 100, 2),
            "x_m": self.x, "y_m": self.y,
        }


@dataclass(frozen=True, slots=True)
class AvoidanceRecord:
    """One stop-turn-go: where and how it began, and P_I once the turn starts."""

    t: float
    alpha: float  # rad
    turn: str | None  # "ccw" | "cw"
    speed_at_detection: float | None  # m/s
    braked: bool
    x: float
    y: float
    intermediate: tuple[float, float] | None = None

    @classmethod
    def of(cls, t: float, alpha: float, ev: Transition, pose: Pose) -> AvoidanceRecord:
        """From the protocol's entering transition, with the pose at detection."""
        return cls(t, alpha, ev.turn, ev.speed_at_detection_mps, bool(ev.braked),
                   pose.x, pose.y)

    def as_dict(self) -> dict[str, Any]:
        return {
            "t_s": round(self.t, 4),
            "alpha_deg": round(math.degrees(self.alpha), 2),
            "turn": self.turn,
            "speed_at_detection_mps": round(self.speed_at_detection or 0.0, 4),
            "braked": self.braked,
            "x_m": round(self.x, 4),
            "y_m": round(self.y, 4),
            "intermediate": None if self.intermediate is None
            else [round(c, 4) for c in self.intermediate],
        }


Listener = Callable[[dict[str, Any]], None]


class Journal:
    """The bounded logs and the listeners; the one writer of each log."""

    __slots__ = ("_listeners", "avoidance_total", "avoidances", "detections", "events")

    def __init__(self) -> None:
        self.events: deque[Event] = deque(maxlen=EVENT_LOG)
        self.detections: deque[DetectionRecord] = deque(maxlen=RECORD_LOG)
        self.avoidances: deque[AvoidanceRecord] = deque(maxlen=RECORD_LOG)
        self.avoidance_total = 0
        self._listeners: list[Listener] = []

    def add_listener(self, fn: Listener) -> None:
        self._listeners.append(fn)

    def emit(self, event: Event) -> None:
        """Log `event` and hand its wire form to every listener."""
        self.events.append(event)
        if self._listeners:
            self._tell(event.as_dict())

    def _tell(self, wire: dict[str, Any]) -> None:
        for fn in self._listeners:
            try:
                fn(wire)
            except Exception:  # a faulty listener must not stop the robot's control
                log.exception("event listener failed")

    def detection(self, record: DetectionRecord) -> None:
        """Log a rising obstacle flag; listeners get it as a `detection` event too."""
        self.detections.append(record)
        if self._listeners:
            self._tell({"type": DETECTION, **record.as_dict()})

    def avoidance(self, record: AvoidanceRecord) -> None:
        self.avoidances.append(record)
        self.avoidance_total += 1

    def transition(self, t: float, ev: Transition) -> None:
        """Log a protocol transition; entering TURNING fills in the last avoidance's P_I."""
        if ev.intermediate and ev.to_mode.value == "turning" and self.avoidances:
            self.avoidances[-1] = replace(self.avoidances[-1], intermediate=ev.intermediate)
        self.emit(TransitionEvent(t, ev))
