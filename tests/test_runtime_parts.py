"""The runtime's parts as pure records and steps, by literal tables: the journal's wire
form, the drivetrain's target choice and slew, the mission, the safety holds."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import pytest

from virgort.control import avoidance as av
from virgort.errors import CommandError
from virgort.messages import PlantStatus, Pose, WheelCommand
from virgort.runtime import drivetrain as dr
from virgort.runtime import journal as jr
from virgort.runtime import mission as ms
from virgort.runtime import safety as sf
from virgort.runtime.channels import Stamped
from virgort.runtime.clock import LoopClock, run_virtual
from virgort.runtime.status import HeldMode, MissionStatus, RuntimeStatus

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
    (jr.MissionFailed(6.0, 7, "tumbled"), {"t_s": 6.0, "type": "mission_failed",
                                           "mission": 7, "reason": "tumbled"}),
    (jr.MissionReached(7.0, 7, 2), {"t_s": 7.0, "type": "mission_reached", "mission": 7,
                                    "index": 2}),
    (jr.WaypointReached(8.0, 7, 0), {"t_s": 8.0, "type": "waypoint_reached", "mission": 7,
                                     "index": 0}),
    (jr.SafeStopped(9.0, "stale:pose", None),
     {"t_s": 9.0, "type": "safe_stop", "reason": "stale:pose", "was": None}),
    (jr.Recovered(10.0, "stale:pose"), {"t_s": 10.0, "type": "recovered",
                                        "after": "stale:pose"}),
    (jr.RightOfWay(11.0, "give_way:r2", None),
     {"t_s": 11.0, "type": "right_of_way", "duty": "give_way:r2", "was": None}),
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
        j.emit(jr.WaypointReached(float(i), 1, i))
    assert len(j.events) == jr.EVENT_LOG
    assert j.events[0] == jr.WaypointReached(5.0, 1, 5)
    assert len(got) == jr.EVENT_LOG + 5
    j.avoidance(jr.AvoidanceRecord(1.0, 0.1, "cw", 0.05, True, 0.0, 0.0))
    turning = av.Transition(2.0, av.Mode.STOPPED, av.Mode.TURNING, "settled",
                            intermediate=(0.123456, -0.1))
    j.transition(2.0, turning)
    assert j.avoidances[-1].as_dict()["intermediate"] == [0.1235, -0.1]
    assert j.avoidance_total == 1
    assert got[-1]["type"] == "transition" and got[-1]["to"] == "turning"


# --------------------------------------------------------------------------- drivetrain

LIM = dr.DriveLimits(avoid=av.AvoidParams(), accel=0.5, vmax=0.3, period=0.01,
                     keepalive=0.2, max_age=0.1)
GO = av.WheelTarget(0.1, 0.1, 0.15, "track")
HELD = av.WheelTarget(0.0, 0.0, 2.0, "stop")


def _item(seq: int, t: float = 1.0) -> Stamped[av.WheelTarget]:
    return Stamped(GO, t, seq)


# (state, item, now, overdue) → (target reason, decel, controller_stale, held kept)
SELECT: list[tuple[dr.DriveState, Stamped[av.WheelTarget] | None, float, bool,
                   tuple[str, float, bool, bool]]] = [
    (dr.DriveState(), None, 1.0, False, ("stale:controller", 2.0, False, False)),
    (dr.DriveState(), None, 1.0, True, ("stale:controller", 2.0, True, False)),
    (dr.DriveState(left=0.1, right=0.1), _item(1, t=0.85), 1.0, False,
     ("stale:controller", 0.15, True, False)),
    (dr.DriveState(hold_until_seq=5, held=HELD), _item(3), 1.0, False,
     ("stop", 2.0, False, True)),
    (dr.DriveState(hold_until_seq=5), _item(5), 1.0, False, ("track", 0.15, False, False)),
    (dr.DriveState(hold_until_seq=5, held=HELD, controller_stale=True), _item(6), 1.0, True,
     ("track", 0.15, False, False)),
]


@pytest.mark.parametrize(("state", "item", "now", "overdue", "want"), SELECT)
def test_drivetrain_select(state: dr.DriveState, item: Stamped[av.WheelTarget] | None,
                           now: float, overdue: bool, want: tuple[str, float, bool, bool]) -> None:
    """The tick's target: the controller's, a preempted stop it has not seen, or a
    protective stop (ramp above the stability speed) when its output is stale."""
    new, target = dr.select(state, item, now, LIM, overdue)
    assert (target.reason, target.max_decel, new.controller_stale,
            new.held is not None) == want


# (state, now, target, force) → (left after, sent seq or None)
SLEW: list[tuple[dr.DriveState, float, av.WheelTarget, bool, tuple[float, int | None]]] = [
    # the first command gets one period: 0.5 m/s² · 10 ms
    (dr.DriveState(), 1.0, GO, False, (0.005, 1)),
    # a braking ramp in the same instant as the last tick: no step, nothing sent
    (dr.DriveState(0.1, 0.1, 4, 1.0, 1.0), 1.0, av.WheelTarget(0, 0, 0.15, "brake"), False,
     (0.1, None)),
    # ... unless forced (a preempted stop goes out at once)
    (dr.DriveState(0.1, 0.1, 4, 1.0, 1.0), 1.0, av.WheelTarget(0, 0, 0.15, "brake"), True,
     (0.1, 5)),
    # a stop at the motors' limit gets one period even in the same instant
    (dr.DriveState(0.1, 0.1, 4, 1.0, 1.0), 1.0, HELD, False, (0.08, 5)),
    # an unchanged command is re-sent only after the keepalive
    (dr.DriveState(0.1, 0.1, 4, 1.0, 0.9), 1.01, GO, False, (0.1, None)),
    (dr.DriveState(0.1, 0.1, 4, 1.0, 0.8), 1.01, GO, False, (0.1, 5)),
    # a braking ramp over 10 ms at 0.15 m/s²
    (dr.DriveState(0.1, 0.1, 4, 1.0, 1.0), 1.01, av.WheelTarget(0, 0, 0.15, "brake"), False,
     (0.0985, 5)),
    # a tick 40 ms late brakes one period's worth, not four (one jump would tumble it)
    (dr.DriveState(0.1, 0.1, 4, 1.0, 1.0), 1.05, av.WheelTarget(0, 0, 0.15, "brake"), False,
     (0.0985, 5)),
    # ... and gains one period's speed, not four
    (dr.DriveState(0.05, 0.05, 4, 1.0, 1.0), 1.05, GO, False, (0.055, 5)),
    # a stop at the motors' limit after a late tick takes the time that passed
    (dr.DriveState(0.1, 0.1, 4, 1.0, 1.0), 1.03, HELD, False, (0.04, 5)),
]


@pytest.mark.parametrize(("state", "now", "target", "force", "want"), SLEW)
def test_drivetrain_slew_step(state: dr.DriveState, now: float, target: av.WheelTarget,
                              force: bool, want: tuple[float, int | None]) -> None:
    """One slew step within the limits, and whether a command goes out."""
    new, cmd = dr.slew_step(state, now, target, LIM, force)
    assert new.left == pytest.approx(want[0], abs=1e-12)
    assert (None if cmd is None else cmd.seq) == want[1]
    assert new.last_t == now
    if cmd is not None:
        assert (cmd.left, cmd.reason, new.sent_t, new.seq) == (new.left, target.reason, now,
                                                              cmd.seq)


@pytest.mark.parametrize(("speed", "bounded", "estop", "brake_time"), [
    (0.0, 0.0, math.inf, 0.2),
    (0.04, 0.04, math.inf, 0.04 / 0.15 + 0.2),
    (0.05, 0.05, 0.15, 0.05 / 0.15 + 0.2),
    (0.5, 0.3, 0.15, 0.5 / 0.15 + 0.2),
    (3.0, 0.3, 0.15, 10.0),
    (math.nan, 0.0, None, None),
    (-math.inf, 0.0, None, None),
])
def test_drivetrain_laws(speed: float, bounded: float, estop: float | None,
                         brake_time: float | None) -> None:
    """Wheel speeds are bounded and finite; an e-stop is abrupt only at or below the
    stability speed; the brake time is the ramp plus 0.2 s, at most 10 s."""
    assert dr.bounded(speed, LIM.vmax) == bounded
    if estop is not None and brake_time is not None:
        s = dr.DriveState(speed, speed)
        assert dr.estop_decel(s, LIM) == estop
        assert dr.brake_time(s, LIM) == pytest.approx(brake_time)


class _Recorder:
    """Takes wheel commands and keeps them (stands for the plant's command port)."""

    def __init__(self) -> None:
        self.commands: list[WheelCommand] = []

    def command_wheels(self, cmd: WheelCommand) -> None:
        self.commands.append(cmd)


def test_brake_to_stop_ramps_then_zeroes() -> None:
    """After the tasks: from 0.3 m/s the drivetrain ramps down at brake_decel per
    period while above the stability speed, then sends one final zero named shutdown."""
    rec = _Recorder()
    d = dr.Drivetrain(rec, LIM)  # type: ignore[arg-type]
    d.state = dr.DriveState(0.3, 0.3, 7, 0.0, 0.0)

    async def main() -> None:
        await d.brake_to_stop(LoopClock())

    run_virtual(main())
    lefts = [c.left for c in rec.commands]
    ramp = lefts[:-1]
    steps = [a - b for a, b in zip([0.3, *ramp[:-1]], ramp, strict=True)]
    # (the first forced command may come in the instant of the last one: no step)
    assert all(s == pytest.approx(0.15 * 0.01) for s in steps[1:]), steps
    # the ramp ends with the first command at or below the stability speed
    assert ramp[-2] > 0.04 >= ramp[-1] > 0.04 - 0.0015 - 1e-9
    assert (lefts[-1], rec.commands[-1].reason) == (0.0, "shutdown")
    assert [c.seq for c in rec.commands] == list(range(8, 8 + len(rec.commands)))


# --------------------------------------------------------------------------- mission

TWO = ((0.5, 0.0), (1.0, 0.0))


def _pose(x: float, y: float = 0.0) -> Pose:
    return Pose(t=0.0, seq=0, x=x, y=y, yaw=0.0, v=0.0, omega=0.0)


def test_mission_apply_and_goal() -> None:
    """A new mission gets the next id and starts at its first waypoint; an empty one is
    idle; the goal is the current waypoint, final at the last, none unless active."""
    m = ms.apply(ms.MissionState(id=3), TWO)
    assert (m.id, m.index, m.outcome) == (4, 0, "active")
    assert m.goal() == ms.Goal(0.5, 0.0, 0, False, 4)
    assert replace(m, index=1).goal() == ms.Goal(1.0, 0.0, 1, True, 4)
    assert replace(m, outcome=ms.MissionOutcome.REACHED).goal() is None
    empty = ms.apply(m, ())
    assert (empty.id, empty.outcome, empty.goal()) == (5, ms.MissionOutcome.IDLE, None)


_ACTIVE2 = ms.MissionState(TWO, 1, 0, ms.MissionOutcome.ACTIVE)
_ACTIVE1 = ms.MissionState(TWO[:1], 1, 0, ms.MissionOutcome.ACTIVE)

# (state, pose, mode, tumbled) → (outcome, index, event types)
ADVANCE: list[tuple[ms.MissionState, Pose | None, av.Mode, bool,
                    tuple[str, int, tuple[str, ...]]]] = [
    (ms.MissionState(), _pose(0.5), av.Mode.TRACKING, True, ("idle", 0, ())),
    (_ACTIVE2, _pose(0.0), av.Mode.TRACKING, True, ("failed", 0, ("mission_failed",))),
    (_ACTIVE1, _pose(0.5), av.Mode.DONE, False, ("reached", 0, ("mission_reached",))),
    (_ACTIVE2, _pose(0.5), av.Mode.DONE, False, ("active", 0, ())),
    (_ACTIVE2, _pose(0.47), av.Mode.TRACKING, False, ("active", 1, ("waypoint_reached",))),
    (_ACTIVE2, _pose(0.4), av.Mode.TRACKING, False, ("active", 0, ())),
    (_ACTIVE2, _pose(0.5), av.Mode.DETOUR, False, ("active", 0, ())),
    (replace(_ACTIVE2, index=1), _pose(1.0), av.Mode.TRACKING, False, ("active", 1, ())),
    (_ACTIVE2, None, av.Mode.TRACKING, False, ("active", 0, ())),
    (replace(_ACTIVE1, outcome=ms.MissionOutcome.REACHED), _pose(0.5), av.Mode.DONE, True,
     ("reached", 0, ())),
]


@pytest.mark.parametrize(("state", "pose", "mode", "tumbled", "want"), ADVANCE)
def test_mission_advance(state: ms.MissionState, pose: Pose | None, mode: av.Mode,
                         tumbled: bool, want: tuple[str, int, tuple[str, ...]]) -> None:
    """A tumble fails an active mission; DONE at the final waypoint reaches it; tracking
    within the zone (5 cm here) of an earlier waypoint moves on; nothing else does."""
    new, events = ms.advance(state, 2.0, pose, mode, tumbled, 0.05)
    assert (new.outcome.value, new.index, tuple(e.kind.value for e in events)) == want
    assert all(e.t == 2.0 for e in events)


# --------------------------------------------------------------------------- safety

_STOP = sf.StopReason(stale=("pose",))

# (latches, stop, shutting down, waiting) → (kind, reason) or None
HOLD: list[tuple[sf.Latches, sf.StopReason | None, bool, tuple[str, ...],
                 tuple[str, str] | None]] = [
    (sf.Latches(), None, False, (), None),
    (sf.Latches(), None, False, ("sensor", "link"), ("waiting", "waiting:sensor,link")),
    (sf.Latches(paused=True), None, False, ("link",), ("paused", "paused")),
    (sf.Latches(paused=True), _STOP, False, (), ("safe_stop", "safe_stop:stale:pose")),
    (sf.Latches(estop=True, paused=True), _STOP, False, (), ("estop", "estop")),
    (sf.Latches(estop=True), _STOP, True, (), ("shutdown", "shutdown")),
]


@pytest.mark.parametrize(("latches", "stop", "shutting", "waiting", "want"), HOLD)
def test_hold_precedence(latches: sf.Latches, stop: sf.StopReason | None, shutting: bool,
                         waiting: tuple[str, ...], want: tuple[str, str] | None) -> None:
    """One precedence: shutdown > e-stop > safe stop > pause > waiting for inputs."""
    h = sf.hold(latches, stop, shutting_down=shutting, waiting=waiting)
    assert (None if h is None else (h.kind.value, h.reason)) == want


def test_stop_reason_names_and_kinds() -> None:
    """The wire name lists a jump, then conflicts, then stale inputs; kinds in order."""
    r = sf.StopReason(True, ("runtime", "plant"), ("pose", "sensor"))
    assert str(r) == "pose_jump;conflict:runtime,plant;stale:pose,sensor"
    assert r.kinds == (sf.SafeStopKind.POSE_JUMP, sf.SafeStopKind.CONFLICT,
                       sf.SafeStopKind.STALE)
    assert str(sf.StopReason(stale=("goal",))) == "stale:goal"


LIMITS = sf.SafetyLimits(pose_max_age=0.2, sensor_max_age=0.2, target_max_age=0.5,
                         startup_grace=2.0, recover=0.5, max_wheel_speed=0.3)
_STARTED = sf.SafetyState(started_at=0.0)


def _inputs(now: float, *, pose_t: float | None = None, mag_t: float | None = None,
            goal_t: float | None = None, link: bool = False, conflicts: tuple[str, ...] = (),
            controller_stale: bool = False, active: bool = False, moving: bool = False,
            pose: Pose | None = None, seq: int = 1) -> sf.Inputs:
    item = None if pose_t is None else Stamped(pose or _pose(0.0), pose_t, seq)
    return sf.Inputs(now, item, mag_t, goal_t, link, conflicts, controller_stale, active,
                     moving)


_FRESH = {"pose_t": 0.95, "mag_t": 0.95, "goal_t": 0.95, "link": True}

# (state, inputs) → (stale, stop name, event types)
ASSESS: list[tuple[sf.SafetyState, sf.Inputs, tuple[tuple[str, ...], str | None,
                                                    tuple[str, ...]]]] = [
    # within the start-up grace, nothing has come yet: nothing is stale
    (_STARTED, _inputs(1.0), ((), None, ())),
    # after it, everything is; an idle, still robot is not stopped for that
    (_STARTED, _inputs(3.0), (("goal", "link", "pose", "sensor"), None, ())),
    (_STARTED, _inputs(3.0, active=True),
     (("goal", "link", "pose", "sensor"), "stale:goal,link,pose,sensor", ("safe_stop",))),
    # once one input came, the others are held to their own ages from then
    (replace(_STARTED, first_input_t=0.4), _inputs(1.0, pose_t=0.95, link=True, moving=True),
     (("goal", "sensor"), "stale:goal,sensor", ("safe_stop",))),
    (_STARTED, _inputs(1.0, **{**_FRESH, "pose_t": 0.7}, active=True),
     (("pose",), "stale:pose", ("safe_stop",))),
    # the drivetrain's verdict on the controller joins the stale inputs
    (_STARTED, _inputs(1.0, **_FRESH, controller_stale=True, moving=True),
     ((), "stale:controller", ("safe_stop",))),
    # a conflict holds even an idle robot
    (_STARTED, _inputs(1.0, **_FRESH, conflicts=("runtime",)),
     ((), "conflict:runtime", ("safe_stop",))),
    # all fresh again: the recovery clock starts, then after recover_s the stop lifts
    (replace(_STARTED, stop=_STOP), _inputs(1.0, **_FRESH), ((), "stale:pose", ())),
    (replace(_STARTED, stop=_STOP, fresh_since=0.6), _inputs(1.0, **_FRESH),
     ((), "stale:pose", ())),
    (replace(_STARTED, stop=_STOP, fresh_since=0.5), _inputs(1.0, **_FRESH),
     ((), None, ("recovered",))),
]


@pytest.mark.parametrize(("state", "inputs", "want"), ASSESS)
def test_assess(state: sf.SafetyState, inputs: sf.Inputs,
                want: tuple[tuple[str, ...], str | None, tuple[str, ...]]) -> None:
    """Input ages against their limits (with the start-up grace), and the safe stop:
    latched while there is something to stop (or always, for a conflict or a jump),
    lifted after `recover_s` of fresh inputs."""
    new, events = sf.assess(state, inputs, LIMITS)
    got = (tuple(sorted(new.stale)), None if new.stop is None else str(new.stop),
           tuple(e.kind.value for e in events))
    assert got == want


def test_pose_jump_latches_until_cleared() -> None:
    """A pose farther than 1.5 × the wheel speed limit × the gap + 2 cm from the last is
    a jump: held even idle, until `cleared` (a reset); other stops survive a reset."""
    s0 = replace(_STARTED, last_pose=(1, 1.0, _pose(0.0)))
    s1, ev = sf.assess(s0, _inputs(1.1, **{**_FRESH, "pose_t": 1.1}, pose=_pose(0.5), seq=2),
                       LIMITS)
    assert s1.pose_jump == "pose jumped 50.0 cm in 0.100 s (at most 6.5 cm possible)"
    assert (str(s1.stop), [e.kind.value for e in ev]) == ("pose_jump", ["safe_stop"])
    ok, _ = sf.assess(s0, _inputs(1.1, **{**_FRESH, "pose_t": 1.1}, pose=_pose(0.06), seq=2),
                      LIMITS)
    assert ok.pose_jump is None and ok.stop is None
    assert sf.cleared(s1, False).stop is None and sf.cleared(s1, False).pose_jump is None
    assert str(sf.cleared(s1, True).stop) == "pose_jump"  # the controller is still stale


def test_health_notes_and_refusals() -> None:
    """The log names what changed; a motion command is refused while e-stopped or held."""
    old = sf.SafetyState(stale=frozenset({"pose"}), conflicts=("runtime",))
    new = sf.SafetyState(stale=frozenset({"link"}))
    assert sf.health_notes(old, new) == ("input ok again: pose", "input stale: link",
                                         "conflict gone (was runtime)")
    assert sf.waiting(False, True) == ("sensor",)
    sf.refuse_motion(sf.Latches(paused=True), None)
    with pytest.raises(CommandError) as e:
        sf.refuse_motion(sf.Latches(estop=True), None)
    assert e.value.code == "estopped"
    with pytest.raises(CommandError) as e:
        sf.refuse_motion(sf.Latches(), "plant link down")
    assert e.value.code == "held"


# --------------------------------------------------------------------------- status


def test_status_wire_form() -> None:
    """`RuntimeStatus.as_dict()` is the runtime/status body: these keys in this order,
    enums as their strings, degrees only here, lists for tuples."""
    st = RuntimeStatus(
        robot="r1", t=1.5, running=True, mode=HeldMode.SAFE_STOP, avoid_mode=av.Mode.DETOUR,
        hold="safe_stop:stale:pose",
        mission=MissionStatus.of(ms.MissionState(TWO, 2, 1, ms.MissionOutcome.ACTIVE),
                                 ms.Goal(1.0, 0.0, 1, True, 2)),
        paused=True, estop=False, safe_stop="stale:pose", stale=("pose",), conflicts=(),
        pose=Pose(t=1.0, seq=3, x=0.1, y=0.2, yaw=math.pi / 2, v=0.01, omega=0.0),
        pose_age=0.5, wheels=(0.0, 0.0), obstacle_flag=False, avoidance_events=1,
        link_ok=True, plant=PlantStatus(t=1.0, seq=1, faults=("x",), counters={"n": 1}),
        tasks={}, channels={}, right_of_way="give_way:r2")
    assert st.as_dict() == {
        "robot": "r1", "t": 1.5, "running": True, "mode": "safe_stop",
        "avoid_mode": "detour", "hold": "safe_stop:stale:pose",
        "mission": {"state": "active", "id": 2, "index": 1, "waypoints": 2,
                    "goal": [1.0, 0.0]},
        "paused": True, "estop": False, "safe_stop": "stale:pose", "stale": ["pose"],
        "conflicts": [],
        "pose": {"x_m": 0.1, "y_m": 0.2, "yaw_deg": 90.0, "v_mps": 0.01, "age_s": 0.5},
        "wheels": {"left_mps": 0.0, "right_mps": 0.0}, "obstacle_flag": False,
        "avoidance_events": 1, "link_ok": True,
        "plant": {"tumbled": False, "contact": False, "watchdog_stopped": False,
                  "faults": ["x"], "counters": {"n": 1}},
        "tasks": {}, "channels": {}, "right_of_way": "give_way:r2",
    }
    assert list(st.as_dict()) == ["robot", "t", "running", "mode", "avoid_mode", "hold",
                                  "mission", "paused", "estop", "safe_stop", "stale",
                                  "conflicts", "pose", "wheels", "obstacle_flag",
                                  "avoidance_events", "link_ok", "plant", "tasks", "channels",
                                  "right_of_way"]
    assert type(st.as_dict()["mode"]) is str and type(st.as_dict()["mission"]["state"]) is str
