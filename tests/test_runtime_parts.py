"""The runtime's parts as pure records and steps, by literal tables: the journal's wire
form, the drivetrain's target choice and slew, the mission, the safety holds."""

from __future__ import annotations

import math
from typing import Any

import pytest

from virgort.control import avoidance as av
from virgort.runtime import journal as jr

# --------------------------------------------------------------------------- journal

_TR = av.Transition(1.0, av.Mode.TRACKING, av.Mode.BRAKING, "obstacle", alpha_deg=-10.0,
                    turn="ccw", speed_at_detection_mps=0.05, braked=True)

EVENTS: list[tuple[jr.Event, dict[str, Any]]] = [
    (jr.Stopped(1.23456), {"t_s": 1.2346, "type": "stop", "reason": "command"}),
    (jr.Resumed(2.0), {"t_s": 2.0, "type": "resume"}),
    (jr.Estopped(0.00004), {"t_s": 0.0, "type": "estop"}),
    (jr.Reset(3.0, estop=True, safe_stop="pose_jump"),
     {"t_s": 3.0, "type": "reset", "estop": True, "safe_stop": "pose_jump"}),
    (jr.ConfigChanged(4.0, {"detector.threshold_ut": 3.0}),
     {"t_s": 4.0, "type": "config", "changes": {"detector.threshold_ut": 3.0}}),
    (jr.MissionStarted(5.0, 7, 3), {"t_s": 5.0, "type": "mission", "id": 7, "waypoints": 3}),
    (jr.MissionFailed(6.0, "tumbled"), {"t_s": 6.0, "type": "mission_failed",
                                        "reason": "tumbled"}),
    (jr.MissionReached(7.0, 2), {"t_s": 7.0, "type": "mission_reached", "index": 2}),
    (jr.WaypointReached(8.0, 0), {"t_s": 8.0, "type": "waypoint_reached", "index": 0}),
    (jr.SafeStopped(9.0, "stale:pose", None),
     {"t_s": 9.0, "type": "safe_stop", "reason": "stale:pose", "was": None}),
    (jr.Recovered(10.0, "stale:pose"), {"t_s": 10.0, "type": "recovered",
                                        "after": "stale:pose"}),
    (jr.TransitionEvent(1.00001, _TR),
     {"t_s": 1.0, "type": "transition", "from": "tracking", "to": "braking",
      "reason": "obstacle", "alpha_deg": -10.0, "turn": "ccw",
      "speed_at_detection_mps": 0.05, "braked": True, "intermediate": None}),
]


@pytest.mark.parametrize(("event", "wire"), EVENTS, ids=[w["type"] for _, w in EVENTS])
def test_event_wire_form(event: jr.Event, wire: dict[str, Any]) -> None:
    """Each typed event's `as_dict()` is its wire form: keys in order, t_s to 0.1 ms."""
    out = event.as_dict()
    assert out == wire
    assert list(out) == list(wire)


def test_every_event_type_has_a_record() -> None:
    """Each wire `type` is produced by exactly one record in the table above."""
    assert sorted(w["type"] for _, w in EVENTS) == sorted(e.value for e in jr.EventType)


def test_records_convert_units_only_at_the_edge() -> None:
    """Detections and avoidances keep SI; `as_dict()` gives degrees, µT, cm, rounded."""
    d = jr.DetectionRecord(1.00004, math.radians(-30.0), 4.567e-6, 0.0512, 0.1, None)
    assert d.as_dict() == {"t_s": 1.0, "alpha_deg": -30.0, "magnitude_ut": 4.57,
                           "distance_cm": 5.12, "x_m": 0.1, "y_m": None}
    assert jr.DetectionRecord(0.0, 0.0, 0.0, None, None, None).as_dict()["distance_cm"] is None
    a = jr.AvoidanceRecord(2.0, math.radians(12.5), "cw", None, False, 0.123456, -0.5)
    assert a.as_dict() == {"t_s": 2.0, "alpha_deg": 12.5, "turn": "cw",
                           "speed_at_detection_mps": 0.0, "braked": False,
                           "x_m": 0.1235, "y_m": -0.5, "intermediate": None}


def test_journal_logs_are_bounded_and_turning_fills_in_p_i() -> None:
    """The logs keep their last entries only; the transition into TURNING puts P_I
    (rounded at the edge) on the latest avoidance; a failing listener is isolated."""
    j = jr.Journal()
    got: list[dict[str, Any]] = []
    j.add_listener(lambda e: (_ for _ in ()).throw(RuntimeError("bad listener")))
    j.add_listener(got.append)
    for i in range(jr.EVENT_LOG + 5):
        j.emit(jr.WaypointReached(float(i), i))
    assert len(j.events) == jr.EVENT_LOG
    assert j.events[0] == jr.WaypointReached(5.0, 5)
    assert len(got) == jr.EVENT_LOG + 5
    j.avoidance(jr.AvoidanceRecord(1.0, 0.1, "cw", 0.05, True, 0.0, 0.0))
    turning = av.Transition(2.0, av.Mode.STOPPED, av.Mode.TURNING, "settled",
                            intermediate=(0.123456, -0.1))
    j.transition(2.0, turning)
    assert j.avoidances[-1].as_dict()["intermediate"] == [0.1235, -0.1]
    assert j.avoidance_total == 1
    assert got[-1]["type"] == "transition" and got[-1]["to"] == "turning"
