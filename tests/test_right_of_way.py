"""The right-of-way rule (virgort/control/right_of_way.py): literal tables of meetings
and their duties, and properties over random scenes: of two robots in conflict exactly
one gives way (head-on aside), the waits among stopped robots go down the id order (no
deadlock), and the duties do not depend on where the scene is or how it is turned."""

from __future__ import annotations

import math
import os
from dataclasses import replace

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from virgort.control.kinematics import wrap_angle
from virgort.control.right_of_way import (
    Body,
    Duty,
    Encounter,
    RightOfWayParams,
    bearing,
    closest_approach,
    decide,
    encounter,
    gives_way,
)

P = RightOfWayParams()
V = 0.03  # m/s, cruise
D = math.radians


def body(rid: str, x: float, y: float, heading_deg: float, speed: float = V,
         moving: bool = True) -> Body:
    return Body(rid, x, y, D(heading_deg), speed, moving)


# me: "r5" at the origin heading +x (east) at cruise; the neighbour as listed.
ME = body("r5", 0.0, 0.0, 0.0)
TABLE = [
    # what, neighbour, encounter from me, my duty
    ("head-on", body("r7", 0.3, 0.0, 180.0), Encounter.HEAD_ON, Duty.KEEP_RIGHT),
    ("head-on, lower id: both keep right", body("r1", 0.3, 0.01, 180.0),
     Encounter.HEAD_ON, Duty.KEEP_RIGHT),
    ("crossing from the right: give way", body("r7", 0.15, -0.15, 90.0),
     Encounter.CROSSING, Duty.GIVE_WAY),
    ("crossing from the left: stand on", body("r7", 0.15, 0.15, -90.0),
     Encounter.CROSSING, Duty.STAND_ON),
    ("crossing from the left, lower id: still stand on", body("r1", 0.15, 0.15, -90.0),
     Encounter.CROSSING, Duty.STAND_ON),
    ("overtaking a slower robot ahead: give way", body("r7", 0.1, 0.0, 0.0, 0.01),
     Encounter.OVERTAKING, Duty.GIVE_WAY),
    ("overtaken by a faster robot behind: stand on", body("r7", -0.1, 0.0, 0.0, 0.06),
     Encounter.OVERTAKEN, Duty.STAND_ON),
    ("beyond range: nothing", body("r7", 0.8, -0.8, 90.0, 0.06), Encounter.NONE,
     Duty.STAND_ON),
    ("crossing far behind me: no conflict", body("r7", -0.3, -0.15, 90.0),
     Encounter.NONE, Duty.STAND_ON),
    ("diverging: no conflict", body("r7", 0.1, -0.1, -60.0), Encounter.NONE,
     Duty.STAND_ON),
    ("parallel, 20 cm apart: no conflict", body("r7", 0.0, -0.2, 0.0), Encounter.NONE,
     Duty.STAND_ON),
    ("stopped on my right, higher id: not waited for",
     body("r7", 0.15, -0.15, 90.0, moving=False), Encounter.CROSSING, Duty.STAND_ON),
    ("stopped on my right, lower id: waited for",
     body("r1", 0.15, -0.15, 90.0, moving=False), Encounter.CROSSING, Duty.GIVE_WAY),
]


@pytest.mark.parametrize(("what", "other", "kind", "duty"), TABLE, ids=[r[0] for r in TABLE])
def test_each_meeting_gets_its_duty(what: str, other: Body, kind: Encounter,
                                    duty: Duty) -> None:
    assert encounter(ME, other, P) is kind, what
    got = decide(ME, (other,), P)
    assert got.duty is duty, what
    assert got.toward == (None if duty is Duty.STAND_ON else other.rid)


def test_the_other_side_of_a_crossing_stands_on() -> None:
    other = body("r7", 0.15, -0.15, 90.0)  # has me on its left
    assert decide(other, (ME,), P).duty is Duty.STAND_ON
    assert decide(ME, (other,), P).duty is Duty.GIVE_WAY


def test_give_way_wins_over_keep_right_and_names_its_robot() -> None:
    head_on = body("r7", 0.3, 0.0, 180.0)
    from_right = body("r8", 0.15, -0.15, 90.0)
    got = decide(ME, (head_on, from_right), P)
    assert (got.duty, got.toward) == (Duty.GIVE_WAY, "r8")


def test_closest_approach_of_two_crossing_robots() -> None:
    t, d = closest_approach(ME, body("r7", 0.15, -0.15, 90.0))
    assert t == pytest.approx(5.0) and d == pytest.approx(0.0, abs=1e-12)


coord = st.floats(-0.4, 0.4)
heading = st.floats(-math.pi, math.pi)
speed = st.floats(0.0, 0.06)
ids = st.sampled_from([f"r{i}" for i in range(1, 10)])
bodies = st.builds(Body, ids, coord, coord, heading, speed, st.booleans())


@settings(max_examples=3000, deadline=None)
@given(bodies, bodies)
def test_of_two_robots_in_conflict_exactly_one_gives_way(a: Body, b: Body) -> None:
    if a.rid == b.rid:
        return
    kind = encounter(a, b, P)
    assert (kind is Encounter.NONE) == (encounter(b, a, P) is Encounter.NONE)
    if kind in (Encounter.NONE, Encounter.HEAD_ON):
        assert not gives_way(a, b, P) and not gives_way(b, a, P)
    else:
        assert gives_way(a, b, P) != gives_way(b, a, P)


@settings(max_examples=500, deadline=None)
@given(st.lists(st.tuples(coord, coord, heading), min_size=2, max_size=8))
def test_waits_among_stopped_robots_go_down_the_id_order(poses: list) -> None:
    """All robots stopped (each still means to drive at cruise): a robot waits only for
    a lower id, so the lowest id waits for no one and the waits cannot close a cycle."""
    scene = [Body(f"r{i}", x, y, h, V, moving=False) for i, (x, y, h) in enumerate(poses)]
    assume(all(math.hypot(a.x - b.x, a.y - b.y) >= 0.06 for a in scene for b in scene
               if a is not b))
    for i, me in enumerate(scene):
        got = decide(me, tuple(o for o in scene if o is not me), P)
        if got.duty is Duty.GIVE_WAY:
            assert got.toward is not None and int(got.toward[1:]) < i, (me.rid, got)
    assert decide(scene[0], tuple(scene[1:]), P).duty is not Duty.GIVE_WAY


def _moved(b: Body, dx: float, dy: float, turn: float) -> Body:
    c, s = math.cos(turn), math.sin(turn)
    return Body(b.rid, c * b.x - s * b.y + dx, s * b.x + c * b.y + dy, b.heading + turn,
                b.speed, b.moving)


@settings(max_examples=int(os.environ.get("VIRGORT_ROW_EXAMPLES", "1000")), deadline=None)
@given(bodies, st.lists(bodies, min_size=1, max_size=4), coord, coord, heading)
def test_duties_do_not_depend_on_where_the_scene_is(me: Body, others: list, dx: float,
                                                    dy: float, turn: float) -> None:
    """Moving and turning the whole scene keeps every duty (away from the sector edges,
    where rounding may flip a view and the id tie-break decides)."""
    assume(all(math.hypot(o.x - me.x, o.y - me.y) >= 0.06 for o in others))  # 6 cm balls
    got = decide(me, tuple(others), P)
    moved = decide(_moved(me, dx, dy, turn), tuple(_moved(o, dx, dy, turn) for o in others),
                   P)
    if got != moved:
        # only a scene on a threshold may differ: nudging it must change the answer too
        edge = [abs(abs(bearing(x, y)) - e) for o in others for x, y in ((me, o), (o, me))
                for e in (P.head_on_rad, P.stern_rad, 0.0, math.pi)]
        assert min(edge) < 1e-6 or _near_conflict_edge(me, others), (got, moved)


def _near_conflict_edge(me: Body, others: list) -> bool:
    """Whether a distance or heading threshold of the rule is within rounding."""
    for o in others:
        ds = [closest_approach(me, o)[1], closest_approach(replace(me, speed=0.0), o)[1],
              closest_approach(me, replace(o, speed=0.0))[1]]
        edges = [abs(d - P.safe_distance_m) for d in ds]
        edges.append(abs(math.hypot(o.x - me.x, o.y - me.y) - P.range_m))
        recip = abs(wrap_angle(o.heading - me.heading - math.pi))
        edges.append(abs(recip - 2 * P.head_on_rad))
        if min(edges) < 1e-6:
            return True
    return False
