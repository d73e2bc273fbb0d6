"""Who yields when two robots meet: a right-of-way rule after the rules of the road at
sea, over the neighbours' poses (docs/control.md, "Right of way"). Pure: frozen bodies
in, one duty out; the runtime follows the neighbours' poses, ages them, and acts on it.

Head-on, both keep right. Crossing, the robot that has the other on its right gives way
(stops and waits until the other has passed). Overtaking, the overtaking robot gives
way. Whatever the geometry, of two robots in conflict exactly one gives way (head-on
aside), ties going to the lower robot id. A robot never waits for one that is standing
still unless that one has the lower id, so the waits among stopped robots follow the id
order and cannot close a cycle: no deadlock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

from virgort.control.kinematics import wrap_angle


class Duty(StrEnum):
    """What a robot must do about its neighbours (a `str`, for the wire and status)."""

    STAND_ON = "stand_on"  # keep course and speed
    GIVE_WAY = "give_way"  # stop and wait until the other has passed
    KEEP_RIGHT = "keep_right"  # head-on: steer to the right of the other


class Encounter(StrEnum):
    """The kind of meeting, from one robot's view."""

    NONE = "none"
    HEAD_ON = "head_on"
    CROSSING = "crossing"
    OVERTAKING = "overtaking"  # this robot overtakes the other
    OVERTAKEN = "overtaken"  # the other overtakes this robot


@dataclass(frozen=True, slots=True)
class Body:
    """A robot as the rule sees it: id, position (m), heading (rad), speed (m/s ≥ 0).

    For the deciding robot, `speed` is the speed it means to drive (its cruise), so a
    robot that stopped to give way still sees the conflict it stopped for; for a
    neighbour it is the speed its pose reports."""

    rid: str
    x: float
    y: float
    heading: float
    speed: float


@dataclass(frozen=True, slots=True)
class RightOfWayParams:
    """Thresholds of the rule (SI: m, s, rad, m/s)."""

    range_m: float = 0.5  # neighbours farther than this are not considered
    safe_distance_m: float = 0.12  # closest approach (centres) below this is a conflict
    horizon_s: float = 6.0  # conflicts further ahead in time than this are ignored
    head_on_rad: float = math.radians(15.0)  # bearing and reciprocal-heading tolerance
    stern_rad: float = math.radians(112.5)  # |bearing| beyond this is "from behind"
    moving_mps: float = 0.005  # below this a neighbour is standing still


@dataclass(frozen=True, slots=True)
class Decision:
    """The duty toward the neighbours, and the neighbour it is owed to (None: none)."""

    duty: Duty
    toward: str | None = None
    encounter: Encounter = Encounter.NONE


def closest_approach(a: Body, b: Body) -> tuple[float, float]:
    """(time s, distance m) of the closest approach of `a` and `b` on straight courses
    at their speeds; time 0 when they are already separating or both still."""
    rx, ry = b.x - a.x, b.y - a.y
    vx = b.speed * math.cos(b.heading) - a.speed * math.cos(a.heading)
    vy = b.speed * math.sin(b.heading) - a.speed * math.sin(a.heading)
    vv = vx * vx + vy * vy
    t = 0.0 if vv < 1e-12 else max(0.0, -(rx * vx + ry * vy) / vv)
    return t, math.hypot(rx + vx * t, ry + vy * t)


def bearing(a: Body, b: Body) -> float:
    """Where `b` is seen from `a`, relative to `a`'s heading (rad, CCW +: + is left)."""
    return wrap_angle(math.atan2(b.y - a.y, b.x - a.x) - a.heading)


def in_conflict(a: Body, b: Body, p: RightOfWayParams) -> bool:
    """Whether `a` and `b` would pass closer than the safe distance within the horizon
    (or are that close now), both within range."""
    if math.hypot(b.x - a.x, b.y - a.y) > p.range_m:
        return False
    t, d = closest_approach(a, b)
    return d < p.safe_distance_m and t <= p.horizon_s


def encounter(a: Body, b: Body, p: RightOfWayParams) -> Encounter:
    """The kind of meeting of `a` with `b`, from `a`'s view (NONE: no conflict)."""
    if not in_conflict(a, b, p):
        return Encounter.NONE
    ab, ba = bearing(a, b), bearing(b, a)
    reciprocal = abs(wrap_angle(b.heading - a.heading - math.pi)) <= 2 * p.head_on_rad
    if abs(ab) <= p.head_on_rad and abs(ba) <= p.head_on_rad and reciprocal:
        return Encounter.HEAD_ON
    if abs(ba) > p.stern_rad and abs(ab) <= p.stern_rad:
        return Encounter.OVERTAKING  # a comes up from behind b
    if abs(ab) > p.stern_rad and abs(ba) <= p.stern_rad:
        return Encounter.OVERTAKEN
    return Encounter.CROSSING


def _gives_way_by_geometry(kind: Encounter, a: Body, b: Body) -> bool:
    if kind is Encounter.OVERTAKING:
        return True
    if kind is Encounter.CROSSING:
        return bearing(a, b) < 0.0  # b on a's right
    return False


def gives_way(a: Body, b: Body, p: RightOfWayParams) -> bool:
    """Whether `a` must give way to `b` (false under no conflict, and head-on, where
    both keep right). Antisymmetric over a conflicting pair: where the two views agree
    (both or neither would give way, at a sector's edge) the higher id gives way."""
    kind = encounter(a, b, p)
    if kind in (Encounter.NONE, Encounter.HEAD_ON):
        return False
    mine = _gives_way_by_geometry(kind, a, b)
    theirs = _gives_way_by_geometry(encounter(b, a, p), b, a)
    if mine == theirs:
        return a.rid > b.rid
    return mine


def decide(me: Body, neighbours: tuple[Body, ...], p: RightOfWayParams) -> Decision:
    """`me`'s duty toward its neighbours (each with a fresh pose: stale ones are left
    out by the caller). Give way wins over keep right, keep right over stand on; among
    neighbours of one duty, the nearest in time is named. A neighbour standing still
    is owed way only if its id is lower (it may be waiting for someone else: waits
    among stopped robots go down the id order, so they end)."""
    best: tuple[int, float, Body, Encounter] | None = None
    for other in neighbours:
        if other.rid == me.rid:
            continue
        kind = encounter(me, other, p)
        if kind is Encounter.NONE:
            continue
        if kind is Encounter.HEAD_ON:
            rank = 1
        elif gives_way(me, other, p) and (other.speed >= p.moving_mps or other.rid < me.rid):
            rank = 2
        else:
            continue
        t, _ = closest_approach(me, other)
        if best is None or (rank, -t) > (best[0], -best[1]):
            best = (rank, t, other, kind)
    if best is None:
        return Decision(Duty.STAND_ON)
    duty = Duty.GIVE_WAY if best[0] == 2 else Duty.KEEP_RIGHT
    return Decision(duty, best[2].rid, best[3])
