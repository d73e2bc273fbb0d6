"""`virgort.client`'s parts with no process alive: the runtime's wire forms read back
into its own records (round trips), malformed records refused naming the field, the
mission bookkeeping behind `wait` as tables, and the package's import weight."""

from __future__ import annotations

import asyncio
import contextlib
import math
import subprocess
import sys
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs

import virgort.client as vc
from tests.helpers import ROOT
from virgort.client import wire
from virgort.client.errors import BadRequest, Busy, ProtocolError, RemoteError, remote_error
from virgort.client.missions import MissionTracker
from virgort.client.types import Ending, MissionResult, PlantLink, UnknownEvent
from virgort.control import avoidance as av
from virgort.messages import PlantStatus, Pose
from virgort.runtime import journal as jr
from virgort.runtime import mission as ms
from virgort.runtime.status import HeldMode, MissionStatus, RuntimeStatus
from virgort.transport import codec

TRANSITION = av.Transition(2.5, av.Mode.TRACKING, av.Mode.BRAKING, "obstacle", -31.5,
                           "ccw", 0.03, True, (0.1, 0.2))
EVENTS: list[wire.RuntimeEvent] = [
    jr.Stopped(1.0), jr.Resumed(2.0), jr.Estopped(0.5),
    jr.Reset(3.0, estop=True, safe_stop="pose_jump"),
    jr.ConfigChanged(4.0, {"detector.threshold_ut": 3.0}),
    jr.MissionStarted(5.0, 7, 3), jr.MissionFailed(6.0, 7, "tumbled"),
    jr.MissionReached(7.0, 7, 2), jr.WaypointReached(8.0, 7, 0),
    jr.SafeStopped(9.0, "stale:pose", None), jr.Recovered(10.0, "stale:pose"),
    jr.TransitionEvent(2.5, TRANSITION),
    jr.RightOfWay(3.0, "give_way:r2", None),
]


def _published(wire_form: dict[str, Any], seq: int = 1) -> dict[str, Any]:
    """What a subscriber decodes: the event as `RuntimePublisher` puts it."""
    kind = str(wire_form.get("type"))
    return codec.decode_event(codec.encode_event(12.0, seq, kind, codec.jsonable(wire_form)))


def test_every_event_type_is_read_back() -> None:
    """The table covers every `EventType`."""
    assert {e.kind for e in EVENTS if not isinstance(e, (PlantLink, UnknownEvent,
                                                          jr.DetectionRecord))} \
        == set(jr.EventType)


@pytest.mark.parametrize("event", EVENTS, ids=lambda e: type(e).__name__)
def test_event_round_trip(event: Any) -> None:
    """An event's wire form, published and decoded, is the runtime's record again."""
    assert wire.event_of(_published(event.as_dict())) == event
    assert wire.event_type(event) == event.kind.value


def test_detection_and_plant_link_and_unknown_events() -> None:
    rec = jr.DetectionRecord(1.25, math.radians(-30.0), 42e-6, 0.031, 0.5, -0.1)
    got = wire.event_of(_published({"type": jr.DETECTION, **rec.as_dict()}))
    assert isinstance(got, jr.DetectionRecord)
    assert (got.t, got.x, got.y) == (1.25, 0.5, -0.1)
    assert got.alpha == pytest.approx(rec.alpha) and got.magnitude == pytest.approx(42e-6)
    assert got.distance == pytest.approx(0.031)
    link = wire.event_of(_published({"type": "plant_link", "alive": False, "reason": "gone"}))
    assert link == PlantLink(12.0, False, "gone")  # no t_s: the publisher's time
    new = wire.event_of(_published({"t_s": 1.0, "type": "warp", "factor": 9}))
    assert isinstance(new, UnknownEvent) and new.type == "warp" and new.data["factor"] == 9


@pytest.mark.parametrize(("body", "field"), [
    ({"t_s": 1.0, "type": "mission", "waypoints": 1}, "id"),
    ({"t_s": 1.0, "type": "mission", "id": True, "waypoints": 1}, "id"),
    ({"t_s": 1.0, "type": "mission_reached", "index": 0}, "mission"),
    ({"t_s": 1.0, "type": "transition", "from": "tracking", "to": "warp", "reason": "x"},
     "to"),
    ({"t_s": "soon", "type": "estop"}, "t_s"),
])
def test_a_malformed_event_names_its_field(body: dict[str, Any], field: str) -> None:
    with pytest.raises(ProtocolError, match=f"^{field}:"):
        wire.event_of(_published(body))


def _status(**changes: Any) -> RuntimeStatus:
    base: dict[str, Any] = dict(
        robot="r1", t=1.5, running=True, mode=HeldMode.SAFE_STOP, avoid_mode=av.Mode.DETOUR,
        hold="safe_stop:stale:pose",
        mission=MissionStatus(ms.MissionOutcome.ACTIVE, 2, 1, 2, (1.0, 0.0)),
        paused=True, estop=False, safe_stop="stale:pose", stale=("pose",), conflicts=(),
        pose=Pose(t=1.0, seq=0, x=0.1, y=0.2, yaw=math.pi / 2, v=0.01, omega=0.0),
        pose_age=0.5, wheels=(0.01, -0.01), obstacle_flag=False, avoidance_events=1,
        link_ok=True, plant=PlantStatus(t=1.5, seq=0, faults=("x",), counters={"n": 1}),
        tasks={"sensing": {"cycles": 3}}, channels={"pose": {"sent": 1}})
    base.update(changes)
    return RuntimeStatus(**base)


@pytest.mark.parametrize("status", [
    _status(),
    _status(mode=av.Mode.TRACKING, hold=None, pose=None, pose_age=math.inf, plant=None,
            mission=MissionStatus(ms.MissionOutcome.IDLE, 0, 0, 0, None)),
], ids=["held", "bare"])
def test_status_round_trip(status: RuntimeStatus) -> None:
    """A status, published and decoded, is the runtime's record again (the pose without
    its own seq and omega, which the status does not carry)."""
    got = wire.status_of(codec.decode_record(codec.encode_record(
        status.t, 9, codec.jsonable(status.as_dict()))))
    assert got.as_dict() == codec.jsonable(status.as_dict())
    assert got.mission == status.mission and got.mode == status.mode
    if status.pose is None:
        assert got.pose is None and got.pose_age == math.inf
    else:
        assert got.pose is not None
        assert (got.pose.x, got.pose.y, got.pose.v) == (status.pose.x, status.pose.y,
                                                        status.pose.v)
        assert got.pose.yaw == pytest.approx(status.pose.yaw)
        assert got.pose.t == pytest.approx(status.t - status.pose_age)
    assert got.plant == status.plant and got.wheels == status.wheels
    assert got.tasks == status.tasks and got.channels == status.channels


@pytest.mark.parametrize(("change", "field"), [
    ({"mode": "flying"}, "mode"), ({"running": 1}, "running"),
    ({"mission": {"state": "done", "id": 1, "index": 0, "waypoints": 1}}, "mission.state"),
    ({"pose": {"x_m": "0", "y_m": 0.0, "yaw_deg": 0.0, "v_mps": 0.0}}, "x_m"),
])
def test_a_malformed_status_names_its_field(change: dict[str, Any], field: str) -> None:
    d = {**codec.jsonable(_status().as_dict()), **change}
    with pytest.raises(ProtocolError, match=f"^{field}:"):
        wire.status_of(d)


_JSON = hs.recursive(hs.none() | hs.booleans() | hs.integers() | hs.floats(allow_nan=False)
                     | hs.text(max_size=8), lambda inner: hs.lists(inner, max_size=3)
                     | hs.dictionaries(hs.text(max_size=6), inner, max_size=3), max_leaves=8)
_KEYS = hs.sampled_from(["t", "t_s", "type", "kind", "mission", "id", "index", "reason",
                         "from", "to", "intermediate", "pose", "plant", "goal", "wheels",
                         "mode", "robot", "running", "alpha_deg", "changes", "faults"])


@settings(max_examples=300, deadline=None)
@given(base=hs.sampled_from([e.as_dict() for e in EVENTS] + [_status().as_dict()]),
       changes=hs.dictionaries(_KEYS, _JSON, max_size=4))
def test_a_garbled_record_is_a_protocol_error_and_nothing_else(
        base: dict[str, Any], changes: dict[str, Any]) -> None:
    """Any record near a real one is read or refused as `ProtocolError`, never another
    exception (a stream or a wait would die of one)."""
    d = {**codec.jsonable(base), **changes}
    for read in (wire.event_of, wire.status_of):
        with contextlib.suppress(ProtocolError):
            read(d)


def test_the_event_sets_name_journal_types() -> None:
    names = {e.value for e in jr.EventType} | {jr.DETECTION, "plant_link"}
    for group in (vc.AVOIDANCE, vc.MISSION, vc.SAFETY):
        assert group <= names, group - names


def test_remote_codes_map_to_their_leaves() -> None:
    e = remote_error("busy", "rate limit", robot="r1", verb="estop")
    assert type(e) is Busy and isinstance(e, RemoteError) and (e.robot, e.verb) == ("r1",
                                                                                    "estop")
    assert type(remote_error("bad_request", "x", field="x_m")) is BadRequest
    assert type(remote_error("future_code", "x")) is RemoteError  # unknown: the base


# --------------------------------------------------------------------------- the tracker

R, F, C = Ending.REACHED, Ending.FAILED, Ending.CANCELLED
ACTIVE, REACHED = ms.MissionOutcome.ACTIVE, ms.MissionOutcome.REACHED


def _ms(state: ms.MissionOutcome, mid: int) -> MissionStatus:
    return MissionStatus(state, mid, 0, 1, None)


# (what is seen, in order) → how the wait for mission 2 ends (None: still waiting)
TRACK: list[tuple[str, list[Any], MissionResult | None]] = [
    ("its own end", [jr.MissionStarted(0, 2, 1), jr.MissionReached(1, 2, 0)],
     MissionResult(2, R)),
    ("its failure", [jr.MissionFailed(1, 2, "tumbled")], MissionResult(2, F, "tumbled")),
    ("an older mission's end", [jr.MissionReached(1, 1, 0)], None),
    ("its own start", [jr.MissionStarted(0, 2, 1)], None),
    ("a newer start", [jr.MissionStarted(0, 3, 1)], MissionResult(2, C, by=3)),
    ("a status of the older mission reached", [_ms(REACHED, 1)], None),
    ("a status of it active", [_ms(ACTIVE, 2)], None),
    ("a status of it reached", [_ms(REACHED, 2)], MissionResult(2, R)),
    ("a status showing a newer one", [_ms(ACTIVE, 4)], MissionResult(2, C, by=4)),
    ("a late status of it after a newer start",
     [jr.MissionStarted(0, 3, 1), _ms(REACHED, 2)], MissionResult(2, C, by=3)),
    ("a detection and a transition", [jr.TransitionEvent(0, TRANSITION)], None),
]


@pytest.mark.parametrize(("seen", "expect"), [(s, e) for _, s, e in TRACK],
                         ids=[n for n, _, _ in TRACK])
def test_the_wait_for_mission_2(seen: list[Any], expect: MissionResult | None) -> None:
    async def main() -> None:
        t = MissionTracker()
        fut = t.waiter(2)
        for item in seen:
            (t.status if isinstance(item, MissionStatus) else t.event)(item)
        assert (fut.result() if fut.done() else None) == expect
        # and a wait that starts afterwards gets the same answer at once
        late = t.waiter(2)
        assert (late.result() if late.done() else None) == expect
    asyncio.run(main())


def test_the_first_word_on_a_mission_stands_and_old_ends_are_bounded() -> None:
    async def main() -> None:
        t = MissionTracker()
        t.event(jr.MissionReached(1, 2, 0))
        t.event(jr.MissionFailed(2, 2, "tumbled"))
        assert t.result(2) == MissionResult(2, R)
        for m in range(3, 3 + 300):
            t.event(jr.MissionStarted(0, m, 1))
            t.event(jr.MissionReached(0, m, 0))
        assert t.result(302) == MissionResult(302, R)
        assert t.result(2) == MissionResult(2, C, by=302)  # forgotten: only "replaced"
    asyncio.run(main())


def test_a_restart_fails_the_waits_and_forgets_the_old_ids() -> None:
    async def main() -> None:
        t = MissionTracker()
        t.event(jr.MissionStarted(0, 5, 1))
        fut = t.waiter(6)
        t.restarted(RuntimeError("restarted"))
        assert isinstance(fut.exception(), RuntimeError)
        assert t.newest == 0 and t.result(1) is None  # mission 1 of the new runtime: open
    asyncio.run(main())


def test_importing_the_client_loads_no_heavy_module() -> None:
    """`import virgort.client` stays light: no numpy, pydantic, config model, simulator,
    magnetics, harness or plotting, and not even the runtime's records and the codecs
    (they load with the first decoded sample): start-up of scripts and the CLI."""
    out = subprocess.run([sys.executable, "-X", "importtime", "-c", "import virgort.client"],
                         cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    loaded = {line.rsplit("|", 1)[1].strip() for line in out.stderr.splitlines()
              if line.startswith("import time:") and "|" in line}
    heavy = {"numpy", "matplotlib", "pydantic", "virgort.config", "virgort.sim",
             "virgort.magnetics", "virgort.runtime", "virgort.harness", "virgort.control",
             "virgort.detector", "virgort.transport.commands", "virgort.transport.session",
             "virgort.transport.codec", "virgort.messages", "virgort.client.wire"}
    assert "virgort.client" in loaded
    assert not loaded & heavy, sorted(loaded & heavy)
