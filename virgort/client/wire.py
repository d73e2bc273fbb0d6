"""The runtime's wire forms read back into the runtime's own types: a status record into
`virgort.runtime.status.RuntimeStatus`, an event record into its `virgort.runtime.journal`
record, so that a script sees what the runtime logged, in SI, and not dicts.

Units come back to SI here (degrees → rad, µT → T, cm → m); what the wire rounds (event
times to 0.1 ms, detections to 0.01 of their unit) stays rounded. A record that is not the
documented form raises `ProtocolError` naming the field.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

from virgort.client.errors import ProtocolError
from virgort.client.types import PlantLink, UnknownEvent
from virgort.control.avoidance import Mode, Transition
from virgort.messages import PlantStatus, Pose
from virgort.runtime import journal as jr
from virgort.runtime.mission import MissionOutcome
from virgort.runtime.status import HeldMode, MissionStatus, RuntimeStatus

T = TypeVar("T")


RuntimeEvent = jr.Event | jr.DetectionRecord | PlantLink | UnknownEvent
"""What `Robot.events` yields: a journal event, a detection, a plant link change, or an
event this client does not know."""


# --------------------------------------------------------------------------- checked reads


def _get(d: Mapping[str, Any], name: str, kind: type | tuple[type, ...],
         optional: bool = False) -> Any:
    v = d.get(name)
    if v is None and optional:
        return None
    if isinstance(v, bool) and kind is not bool and bool not in (
            kind if isinstance(kind, tuple) else (kind,)):
        raise ProtocolError(f"{name}: expected {kind}, got a boolean")
    if not isinstance(v, kind):
        raise ProtocolError(f"{name}: expected {kind}, got {type(v).__name__}")
    return v


def _num(d: Mapping[str, Any], name: str, optional: bool = False) -> Any:
    v = _get(d, name, (int, float), optional)
    return None if v is None else float(v)


def _obj(d: Mapping[str, Any], name: str) -> Mapping[str, Any] | None:
    return _get(d, name, dict, optional=True)


def _enum(cls: Any, value: Any, name: str) -> Any:
    try:
        return cls(value)
    except ValueError as exc:
        raise ProtocolError(f"{name}: unknown value {value!r}") from exc


def _mode(value: Any, name: str) -> HeldMode | Mode:
    if value in HeldMode._value2member_map_:
        return HeldMode(value)
    return _enum(Mode, value, name)


# --------------------------------------------------------------------------- status


def _checked(read: Callable[[Mapping[str, Any]], T]) -> Callable[[Mapping[str, Any]], T]:
    """`read`, with any slip on a malformed record (a goal that is no pair, faults that
    are no list) raised as `ProtocolError` too."""
    @functools.wraps(read)
    def checked(d: Mapping[str, Any]) -> T:
        if not isinstance(d, Mapping):
            raise ProtocolError(f"record: expected an object, got {type(d).__name__}")
        try:
            return read(d)
        except (TypeError, ValueError, IndexError, KeyError) as exc:
            raise ProtocolError(f"record: {type(exc).__name__}: {exc}") from exc
    return checked


@_checked
def status_of(d: Mapping[str, Any]) -> RuntimeStatus:
    """A `RuntimeStatus` from its wire form (a status publication or a `status` reply).

    The pose comes back without its own stamp: `t` is the status time less its age, `seq`
    is 0 and `omega` 0 (the status does not carry them); the plant status likewise.

    Parameters
    ----------
    d : Mapping
        The decoded JSON object.

    Returns
    -------
    RuntimeStatus
        The runtime's own status record.

    Raises
    ------
    ProtocolError
        If a field is missing or of the wrong type.
    """
    t = _num(d, "t")
    m = _obj(d, "mission") or {}
    goal = m.get("goal")
    mission = MissionStatus(_enum(MissionOutcome, m.get("state"), "mission.state"),
                            _get(m, "id", int), _get(m, "index", int),
                            _get(m, "waypoints", int),
                            None if goal is None else (float(goal[0]), float(goal[1])))
    p = _obj(d, "pose")
    age = math.inf if p is None or p.get("age_s") is None else _num(p, "age_s")
    pose = None if p is None else Pose(
        t - age if math.isfinite(age) else t, 0, _num(p, "x_m"), _num(p, "y_m"),
        math.radians(_num(p, "yaw_deg")), _num(p, "v_mps"))
    w = _obj(d, "wheels") or {}
    pl = _obj(d, "plant")
    plant = None if pl is None else PlantStatus(
        t, 0, bool(pl.get("tumbled")), bool(pl.get("contact")),
        bool(pl.get("watchdog_stopped")), tuple(pl.get("faults") or ()),
        dict(pl.get("counters") or {}))
    return RuntimeStatus(
        robot=_get(d, "robot", str), t=t, running=_get(d, "running", bool),
        mode=_mode(d.get("mode"), "mode"), avoid_mode=_enum(Mode, d.get("avoid_mode"),
                                                            "avoid_mode"),
        hold=_get(d, "hold", str, optional=True), mission=mission,
        paused=_get(d, "paused", bool), estop=_get(d, "estop", bool),
        safe_stop=_get(d, "safe_stop", str, optional=True),
        stale=tuple(d.get("stale") or ()), conflicts=tuple(d.get("conflicts") or ()),
        pose=pose, pose_age=age,
        wheels=(_num(w, "left_mps", True) or 0.0, _num(w, "right_mps", True) or 0.0),
        obstacle_flag=_get(d, "obstacle_flag", bool),
        avoidance_events=_get(d, "avoidance_events", int),
        link_ok=_get(d, "link_ok", bool), plant=plant,
        tasks=dict(_obj(d, "tasks") or {}), channels=dict(_obj(d, "channels") or {}),
    )


# --------------------------------------------------------------------------- events


def _transition(t: float, d: Mapping[str, Any]) -> jr.TransitionEvent:
    pi = d.get("intermediate")
    tr = Transition(t, _enum(Mode, d.get("from"), "from"), _enum(Mode, d.get("to"), "to"),
                    _get(d, "reason", str), _num(d, "alpha_deg", True),
                    _get(d, "turn", str, optional=True),
                    _num(d, "speed_at_detection_mps", True),
                    _get(d, "braked", bool, optional=True),
                    None if pi is None else (float(pi[0]), float(pi[1])))
    return jr.TransitionEvent(t, tr)


def _detection(t: float, d: Mapping[str, Any]) -> jr.DetectionRecord:
    dist = _num(d, "distance_cm", True)
    return jr.DetectionRecord(t, math.radians(_num(d, "alpha_deg")),
                              _num(d, "magnitude_ut") * 1e-6,
                              None if dist is None else dist / 100.0,
                              _num(d, "x_m", True), _num(d, "y_m", True))


@_checked
def event_of(d: Mapping[str, Any]) -> RuntimeEvent:
    """The runtime's record of one event from its wire form (an event publication).

    Parameters
    ----------
    d : Mapping
        The decoded JSON object (`t`, `seq`, `kind` and the event's own fields).

    Returns
    -------
    RuntimeEvent
        The `virgort.runtime.journal` record (`MissionStarted`, `TransitionEvent`, ...),
        a `DetectionRecord`, a `PlantLink`, or an `UnknownEvent`.

    Raises
    ------
    ProtocolError
        If a known event's field is missing or of the wrong type.
    """
    kind = str(d.get("type") or d.get("kind") or "")
    t = _num(d, "t_s", True)
    t = _num(d, "t") if t is None else t
    s = str
    match kind:
        case jr.EventType.STOP:
            return jr.Stopped(t, _get(d, "reason", s))
        case jr.EventType.RESUME:
            return jr.Resumed(t)
        case jr.EventType.ESTOP:
            return jr.Estopped(t)
        case jr.EventType.RESET:
            return jr.Reset(t, _get(d, "estop", bool), _get(d, "safe_stop", s, optional=True))
        case jr.EventType.CONFIG:
            return jr.ConfigChanged(t, dict(_obj(d, "changes") or {}))
        case jr.EventType.MISSION:
            return jr.MissionStarted(t, _get(d, "id", int), _get(d, "waypoints", int))
        case jr.EventType.MISSION_FAILED:
            return jr.MissionFailed(t, _get(d, "mission", int), _get(d, "reason", s))
        case jr.EventType.MISSION_REACHED:
            return jr.MissionReached(t, _get(d, "mission", int), _get(d, "index", int))
        case jr.EventType.WAYPOINT_REACHED:
            return jr.WaypointReached(t, _get(d, "mission", int), _get(d, "index", int))
        case jr.EventType.SAFE_STOP:
            return jr.SafeStopped(t, _get(d, "reason", s), _get(d, "was", s, optional=True))
        case jr.EventType.RECOVERED:
            return jr.Recovered(t, _get(d, "after", s))
        case jr.EventType.RIGHT_OF_WAY:
            return jr.RightOfWay(t, _get(d, "duty", s, optional=True),
                                 _get(d, "was", s, optional=True))
        case jr.EventType.TRANSITION:
            return _transition(t, d)
        case jr.DETECTION:
            return _detection(t, d)
        case "plant_link":
            return PlantLink(t, _get(d, "alive", bool), _get(d, "reason", s, optional=True))
    return UnknownEvent(t, kind, dict(d))


def event_type(event: RuntimeEvent) -> str:
    """The wire `type` of an event record (``"mission"``, ``"detection"``, ...).

    Parameters
    ----------
    event : RuntimeEvent
        An event as `event_of` returns it.

    Returns
    -------
    str
        Its type name.
    """
    if isinstance(event, jr.DetectionRecord):
        return jr.DETECTION
    if isinstance(event, PlantLink):
        return "plant_link"
    if isinstance(event, UnknownEvent):
        return event.type
    return event.kind.value
